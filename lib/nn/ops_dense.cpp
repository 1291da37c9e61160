// Matrix products on Eigen (row-major maps over tape buffers; Eigen threads the GEMMs).
#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "core/error.h"
#include "nn/activation_kernels.h"
#include "nn/gemm.h"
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
  const float *g = n.grad, *a = t.node(ia).value, *b = t.node(ib).value;
  const GemmThreads threads(m, k, nn);
  bool fresh = false;  // a fresh buffer is overwritten (beta 0) instead of zeroed and added to
  if (float* ga = t.grad_of(ia, &fresh))
    gemm(false, true, m, k, nn, 1.0f, g, nn, b, nn, fresh ? 0.0f : 1.0f, ga, k);  // ga += g b^T
  if (float* gb = t.grad_of(ib, ia == ib ? nullptr : &fresh))
    gemm(true, false, k, nn, m, 1.0f, a, k, g, nn, ia != ib && fresh ? 0.0f : 1.0f, gb, nn);  // gb += a^T g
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
  const float *x = t.node(ix).value, *w = t.node(iw).value;
  const GemmThreads threads(rows, in, out);
  bool fresh = false;
  if (float* gx = t.grad_of(ix, &fresh))
    gemm(false, false, rows, in, out, 1.0f, gy, out, w, in, fresh ? 0.0f : 1.0f, gx, in);  // gx += g w
  if (float* gw = t.grad_of(iw))
    gemm(true, false, out, in, rows, 1.0f, gy, out, x, in, 1.0f, gw, in);  // gw += g^T x
  if (n.input_count == 3)
    if (float* gb = t.grad_of(t.input(n, 2))) Vec(gb, out) += CMap(gy, rows, out).colwise().sum();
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
  gemm(false, false, as[0], bs[1], as[1], 1.0f, a.data(), as[1], b.data(), bs[1], 0.0f, n.value, bs[1]);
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
  gemm(false, true, rows, out, in, 1.0f, x.data(), in, w.data(), in, 0.0f, n.value, out);  // y = x w^T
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
