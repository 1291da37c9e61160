// Matrix products on Eigen (row-major maps over tape buffers; Eigen threads the GEMMs).
#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "core/error.h"
#include "nn/activation_kernels.h"
#include "nn/flops.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace dn::nn {

namespace {

using MatR = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Map = Eigen::Map<MatR>;
using CMap = Eigen::Map<const MatR>;
using CVec = Eigen::Map<const Eigen::RowVectorXf>;
using Vec = Eigen::Map<Eigen::RowVectorXf>;

// ints = {M, K, N}
void matmul_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int64_t m = n.ints[0], k = n.ints[1], nn = n.ints[2];
  const int32_t ia = t.input(n, 0), ib = t.input(n, 1);
  const CMap g(n.grad, m, nn), a(t.node(ia).value, m, k), b(t.node(ib).value, k, nn);
  const GemmThreads threads(m, k, nn);
  if (float* ga = t.grad_of(ia)) {
    Map(ga, m, k).noalias() += g * b.transpose();
    add_gemm_flops(m, k, nn);
  }
  if (float* gb = t.grad_of(ib)) {
    Map(gb, k, nn).noalias() += a.transpose() * g;
    add_gemm_flops(m, k, nn);
  }
}

// Gradient at the pre-activation, derived from the stored output; grows once per thread and is reused.
const float* preactivation_grad(const float* g, const float* y, int64_t count, Activation act) {
  thread_local std::vector<float> buffer;
  if (static_cast<int64_t>(buffer.size()) < count) buffer.resize(static_cast<size_t>(count));
  float* out = buffer.data();
  if (act == Activation::relu)
    for (int64_t i = 0; i < count; ++i) out[i] = y[i] > 0.0f ? g[i] : 0.0f;
  else
    for (int64_t i = 0; i < count; ++i) out[i] = y[i] > 0.0f ? g[i] : g[i] * (y[i] + 1.0f);
  return out;
}

// ints = {rows, in, out, activation}; inputs x, w[, b]
void linear_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int64_t rows = n.ints[0], in = n.ints[1], out = n.ints[2];
  const auto act = static_cast<Activation>(n.ints[3]);
  const int32_t ix = t.input(n, 0), iw = t.input(n, 1);
  const float* gy = act == Activation::none ? n.grad : preactivation_grad(n.grad, n.value, rows * out, act);
  const CMap g(gy, rows, out), x(t.node(ix).value, rows, in), w(t.node(iw).value, out, in);
  const GemmThreads threads(rows, in, out);
  if (float* gx = t.grad_of(ix)) {
    Map(gx, rows, in).noalias() += g * w;
    add_gemm_flops(rows, in, out);
  }
  if (float* gw = t.grad_of(iw)) {
    Map(gw, out, in).noalias() += g.transpose() * x;
    add_gemm_flops(rows, in, out);
  }
  if (n.input_count == 3)
    if (float* gb = t.grad_of(t.input(n, 2))) Vec(gb, out) += g.colwise().sum();
}

}  // namespace

Var matmul(Var a, Var b) {
  check_same_tape(a, b, "matmul");
  const Shape &as = a.shape(), &bs = b.shape();
  if (as.rank() != 2 || bs.rank() != 2 || as[1] != bs[0])
    fail(DN_EINVAL, "matmul: shapes " + as.str() + " and " + bs.str() + " do not multiply");
  const Var y = a.tape->record(Shape{as[0], bs[1]}, &matmul_backward, {a, b});
  Node& n = a.tape->node(y.id);
  n.ints = {as[0], as[1], bs[1], 0};
  const GemmThreads threads(as[0], as[1], bs[1]);
  Map(n.value, as[0], bs[1]).noalias() = CMap(a.data(), as[0], as[1]) * CMap(b.data(), bs[0], bs[1]);
  add_gemm_flops(as[0], as[1], bs[1]);
  return y;
}

Var linear(Var x, Var w, Var b, Activation act) {
  check_same_tape(x, w, "linear");
  const Shape &xs = x.shape(), &ws = w.shape();
  if (xs.rank() < 1 || ws.rank() != 2 || xs[xs.rank() - 1] != ws[1])
    fail(DN_EINVAL, "linear: input " + xs.str() + " does not match weight " + ws.str());
  const int64_t in = ws[1], out = ws[0], rows = xs.numel() / std::max<int64_t>(in, 1);
  if (b.valid()) {
    check_same_tape(x, b, "linear");
    if (!(b.shape() == Shape{out})) fail(DN_EINVAL, "linear: bias " + b.shape().str() + " for weight " + ws.str());
  }
  const Shape ys = xs.with(-1, out);
  const Var y = b.valid() ? x.tape->record(ys, &linear_backward, {x, w, b})
                          : x.tape->record(ys, &linear_backward, {x, w});
  Node& n = x.tape->node(y.id);
  n.ints = {rows, in, out, static_cast<int64_t>(act)};
  Map yv(n.value, rows, out);
  const GemmThreads threads(rows, in, out);
  yv.noalias() = CMap(x.data(), rows, in) * CMap(w.data(), out, in).transpose();
  add_gemm_flops(rows, in, out);
  if (b.valid()) yv.rowwise() += CVec(b.data(), out);
  float* v = n.value;
  const int64_t count = rows * out;
  // The same expressions as the relu and elu ops, so fused and unfused layers give the same bits.
  if (act == Activation::relu)
    for (int64_t i = 0; i < count; ++i) v[i] = v[i] > 0.0f ? v[i] : 0.0f;
  else if (act == Activation::elu)
    elu_inplace(v, count);
  return y;
}

}  // namespace dn::nn
