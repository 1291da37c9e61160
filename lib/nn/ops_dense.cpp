// Matrix products (nn/gemm.h) and the loops around them: bias, activation and their gradients.
#include <algorithm>
#include <cmath>
#include <vector>

#include "core/error.h"
#include "nn/activation_kernels.h"
#include "nn/gemm.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace dn::nn {

namespace {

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

// Whether a layer's loops (bias, activation and their gradients) run on the threads: for outputs of
// kParallelGrain elements and more, as the elementwise ops. (Also threading the loops of every layer whose
// product is threaded made the quick latent SAC update at 50 x 50, outputs of 245k elements, 1.36x
// slower on 2 threads of a loaded machine: more forks, each waiting for a busy core.)
bool thread_layer_loops(int64_t rows, int64_t out) { return rows * out >= kParallelGrain; }

// The gradient at the pre-activation of one row's columns [c0, c1), from the stored output y (relu:
// y > 0 ? g : 0; elu: y > 0 ? g : g (y + 1), the elu op's derivative y + alpha below 0).
inline void preactivation_row(const float* g, const float* y, float* out, int64_t c0, int64_t c1, Activation act) {
  if (act == Activation::relu)
    for (int64_t j = c0; j < c1; ++j) out[j] = y[j] > 0.0f ? g[j] : 0.0f;
  else
    for (int64_t j = c0; j < c1; ++j) out[j] = y[j] > 0.0f ? g[j] : g[j] * (y[j] + 1.0f);
}

// One pass over the layer's output gradient g [rows, out]: with an activation, the pre-activation gradient
// into a buffer that grows once per thread and is reused (returned; else g is); with `gb`, the bias
// gradient gb[j] += sum over rows of it. The sum has a fixed order: rows in chunks of kRowChunk, each
// chunk's column sums as r0 + ((r1 + r2) + (r3 + r4)) + ... (its tail one by one), then the chunks' sums
// in order. The (row chunk, column block) tiles are spread over the threads when `parallel`; the bits do
// not depend on the split or the thread count.
const float* linear_output_grad(const float* g, const float* y, int64_t rows, int64_t out, Activation act, float* gb,
                                bool parallel) {
  const float* gy = g;
  float* buffer = nullptr;
  if (act != Activation::none) {
    thread_local std::vector<float> storage;
    if (static_cast<int64_t>(storage.size()) < rows * out) storage.resize(static_cast<size_t>(rows * out));
    buffer = storage.data();
    gy = buffer;
  }
  if (!gb) {
    if (buffer) {
#pragma omp parallel for schedule(static) if (parallel)
      for (int64_t i = 0; i < rows; ++i) preactivation_row(g + i * out, y + i * out, buffer + i * out, 0, out, act);
    }
    return gy;
  }
  if (rows <= 0) return gy;
  constexpr int64_t kCols = 256, kRowChunk = 512;
  const int64_t col_blocks = (out + kCols - 1) / kCols, row_chunks = (rows + kRowChunk - 1) / kRowChunk;
  thread_local std::vector<float> partial_storage;
  if (static_cast<int64_t>(partial_storage.size()) < row_chunks * out)
    partial_storage.resize(static_cast<size_t>(row_chunks * out));
  float* partial = partial_storage.data();  // [row_chunks, out]
  const int64_t tiles = row_chunks * col_blocks;
#pragma omp parallel for schedule(static) if (parallel && tiles > 1)
  for (int64_t t = 0; t < tiles; ++t) {
    const int64_t r0 = t / col_blocks * kRowChunk, r1 = std::min(rows, r0 + kRowChunk);
    const int64_t c0 = t % col_blocks * kCols, c1 = std::min(out, c0 + kCols), w = c1 - c0;
    float* acc = partial + t / col_blocks * out + c0;
    const auto row = [&](int64_t i) -> const float* {
      if (buffer) preactivation_row(g + i * out, y + i * out, buffer + i * out, c0, c1, act);
      return gy + i * out + c0;
    };
    const float* first = row(r0);
    for (int64_t j = 0; j < w; ++j) acc[j] = first[j];
    int64_t i = r0 + 1;
    for (; i + 4 <= r1; i += 4) {
      const float *a = row(i), *b = row(i + 1), *c = row(i + 2), *d = row(i + 3);
      for (int64_t j = 0; j < w; ++j) acc[j] += (a[j] + b[j]) + (c[j] + d[j]);
    }
    for (; i < r1; ++i) {
      const float* a = row(i);
      for (int64_t j = 0; j < w; ++j) acc[j] += a[j];
    }
  }
  for (int64_t j = 0; j < out; ++j) {
    float s = partial[j];
    for (int64_t c = 1; c < row_chunks; ++c) s += partial[c * out + j];
    gb[j] += s;
  }
  return gy;
}

// ints = {rows, in, out, activation}; inputs x, w[, b]
void linear_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int64_t rows = n.ints[0], in = n.ints[1], out = n.ints[2];
  const auto act = static_cast<Activation>(n.ints[3]);
  const int32_t ix = t.input(n, 0), iw = t.input(n, 1);
  float* gb = n.input_count == 3 ? t.grad_of(t.input(n, 2)) : nullptr;
  const float* gy = linear_output_grad(n.grad, n.value, rows, out, act, gb, thread_layer_loops(rows, out));
  const float *x = t.node(ix).value, *w = t.node(iw).value;
  const GemmThreads threads(rows, in, out);
  bool fresh = false;
  if (float* gx = t.grad_of(ix, &fresh))
    gemm(false, false, rows, in, out, 1.0f, gy, out, w, in, fresh ? 0.0f : 1.0f, gx, in);  // gx += g w
  if (float* gw = t.grad_of(iw))
    gemm(true, false, out, in, rows, 1.0f, gy, out, x, in, 1.0f, gw, in);  // gw += g^T x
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
  {
    const GemmThreads threads(rows, in, out);
    gemm(false, true, rows, out, in, 1.0f, x.data(), in, w.data(), in, 0.0f, n.value, out);  // y = x w^T
  }
  float* v = n.value;
  const float* bias = b.valid() ? b.data() : nullptr;
  const int64_t count = rows * out;
  // Bias and activation in one pass over fixed blocks of the output (those of elu_inplace, so its kernel
  // sees the same blocks), threaded as thread_layer_loops says; each element alone, so the split changes
  // no value. The same expressions as the relu and elu ops, so fused and unfused layers give the same bits.
  if (bias || act != Activation::none) {
    constexpr int64_t kBlock = kActivationBlock;
    const int64_t blocks = (count + kBlock - 1) / kBlock;
    const bool relu = act == Activation::relu;
#pragma omp parallel for schedule(static) if (thread_layer_loops(rows, out))
    for (int64_t k = 0; k < blocks; ++k) {
      const int64_t e0 = k * kBlock, e1 = std::min(count, e0 + kBlock);
      if (bias || relu)
        for (int64_t i = e0 / out; i * out < e1; ++i) {  // the block's part of each row it touches
          float* r = v + i * out;
          const int64_t c0 = std::max<int64_t>(e0 - i * out, 0), c1 = std::min(e1 - i * out, out);
          if (bias && relu)
            for (int64_t j = c0; j < c1; ++j) {
              const float z = r[j] + bias[j];
              r[j] = z > 0.0f ? z : 0.0f;
            }
          else if (bias)
            for (int64_t j = c0; j < c1; ++j) r[j] += bias[j];
          else
            for (int64_t j = c0; j < c1; ++j) r[j] = r[j] > 0.0f ? r[j] : 0.0f;
        }
      if (act == Activation::elu) {
        Eigen::Map<Eigen::ArrayXf> x(v + e0, e1 - e0);
        elu_block(x, 1.0f);
      }
    }
  }
  return y;
}

}  // namespace dn::nn
