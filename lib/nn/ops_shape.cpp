// Reductions and shape ops: sum/mean, reshape, slice, concat/stack, split.
#include <algorithm>
#include <cstring>
#include <vector>

#include "core/error.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace dn::nn {

namespace {

// Sums run in fixed blocks of double partials combined in order: the result does not depend on threads.
constexpr int64_t kSumBlock = 1 << 14;

// The sum of term(i) for i < count.
template <class Term>
double block_sum(int64_t count, Term term) {
  const int64_t blocks = (count + kSumBlock - 1) / kSumBlock;
  thread_local std::vector<double> partial;  // reused: no allocation per op once grown
  partial.assign(static_cast<size_t>(blocks), 0.0);
  double* parts = partial.data();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
  for (int64_t b = 0; b < blocks; ++b) {
    const int64_t end = std::min(count, (b + 1) * kSumBlock);
    double s = 0.0;
    for (int64_t i = b * kSumBlock; i < end; ++i) s += term(i);
    parts[b] = s;
  }
  double total = 0.0;
  for (double p : partial) total += p;
  return total;
}

double block_sum(const float* x, int64_t count) {
  return block_sum(count, [x](int64_t i) { return x[i]; });
}

// inputs a, b: d/da = 2 (a - b) g, d/db = -2 (a - b) g, in the float order of square(sub(a, b)).
void squared_distance_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ia = t.input(n, 0), ib = t.input(n, 1);
  const float *a = t.node(ia).value, *b = t.node(ib).value;
  bool fa = false, fb = false;  // fresh buffers are written, not added to (one image-sized memset less)
  float* ga = t.grad_of(ia, &fa);
  float* gb = t.grad_of(ib, ia == ib ? nullptr : &fb);
  const float g = n.grad[0];
  const int64_t count = t.node(ia).shape.numel();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
  for (int64_t i = 0; i < count; ++i) {
    const float gd = g * (2.0f * (a[i] - b[i]));
    if (ga) ga[i] = (fa ? 0.0f : ga[i]) + gd;
    if (gb) gb[i] = (fb ? 0.0f : gb[i]) - gd;
  }
}

// floats[0] is the scale (1 for sum, 1/n for mean).
void sum_all_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ix = t.input(n, 0);
  float* gx = t.grad_of(ix);
  if (!gx) return;
  const float g = n.grad[0] * n.floats[0];
  const int64_t count = t.node(ix).shape.numel();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
  for (int64_t i = 0; i < count; ++i) gx[i] += g;
}

Var sum_all(Var x, float scale) {
  if (!x.valid()) fail(DN_EINVAL, "sum of an invalid variable");
  const Var y = x.tape->record(Shape{}, &sum_all_backward, {x});
  Node& n = x.tape->node(y.id);
  n.floats[0] = scale;
  n.value[0] = static_cast<float>(block_sum(x.data(), x.numel()) * scale);
  return y;
}

// The input viewed as [outer, len, inner]: ints = {outer, len, inner}; floats[0] = scale.
void sum_axis_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  float* gx = t.grad_of(t.input(n, 0));
  if (!gx) return;
  const int64_t outer = n.ints[0], len = n.ints[1], inner = n.ints[2];
  const float s = n.floats[0];
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t k = 0; k < len; ++k) {
      float* dst = gx + (o * len + k) * inner;
      const float* g = n.grad + o * inner;
      for (int64_t i = 0; i < inner; ++i) dst[i] += g[i] * s;
    }
}

Var sum_axis(Var x, int axis, bool keepdim, bool average) {
  if (!x.valid()) fail(DN_EINVAL, "sum of an invalid variable");
  const Shape& xs = x.shape();
  const int a = xs.axis(axis);
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < a; ++i) outer *= xs[i];
  for (int i = a + 1; i < xs.rank(); ++i) inner *= xs[i];
  const int64_t len = xs[a];
  const Shape ys = keepdim ? xs.with(a, 1) : xs.removed(a);
  const Var y = x.tape->record(ys, &sum_axis_backward, {x});
  Node& n = x.tape->node(y.id);
  const float scale = average ? 1.0f / static_cast<float>(len) : 1.0f;
  n.ints = {outer, len, inner, 0};
  n.floats[0] = scale;
  const float* xv = x.data();
  thread_local std::vector<double> acc;
  acc.resize(static_cast<size_t>(inner));
  for (int64_t o = 0; o < outer; ++o) {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (int64_t k = 0; k < len; ++k) {
      const float* src = xv + (o * len + k) * inner;
      for (int64_t i = 0; i < inner; ++i) acc[i] += src[i];
    }
    for (int64_t i = 0; i < inner; ++i) n.value[o * inner + i] = static_cast<float>(acc[i] * scale);
  }
  return y;
}

void view_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  float* gx = t.grad_of(t.input(n, 0));
  if (!gx) return;
  const int64_t count = n.shape.numel();
  for (int64_t i = 0; i < count; ++i) gx[i] += n.grad[i];
}

// Concatenation of inputs viewed as [outer, len_i * inner] into [outer, sum(len_i) * inner].
// ints = {outer, inner}; each input's len is read from its own shape via the concat axis in ints[2],
// or is 1 for stack (ints[3] = 1).
int64_t concat_piece(const Tape& t, const Node& n, int i) {
  const Shape& s = t.node(t.input(n, i)).shape;
  return n.ints[3] ? s.numel() / n.ints[0] : s[static_cast<int>(n.ints[2])] * n.ints[1];
}

void concat_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int64_t outer = n.ints[0], row = n.shape.numel() / std::max<int64_t>(outer, 1);
  int64_t offset = 0;
  for (int i = 0; i < n.input_count; ++i) {
    const int64_t piece = concat_piece(t, n, i);
    if (float* gx = t.grad_of(t.input(n, i)))
      for (int64_t o = 0; o < outer; ++o) {
        const float* g = n.grad + o * row + offset;
        float* dst = gx + o * piece;
        for (int64_t k = 0; k < piece; ++k) dst[k] += g[k];
      }
    offset += piece;
  }
}

Var concat_impl(std::span<const Var> xs, const Shape& out, int64_t outer, int64_t inner, int axis, bool stacking) {
  Tape& t = *xs[0].tape;
  const Var y = t.record(out, &concat_backward, xs);
  Node& n = t.node(y.id);
  n.ints = {outer, inner, axis, stacking ? 1 : 0};
  const int64_t row = out.numel() / std::max<int64_t>(outer, 1);
  int64_t offset = 0;
  for (int i = 0; i < static_cast<int>(xs.size()); ++i) {
    const int64_t piece = concat_piece(t, n, i);
    const float* src = xs[i].data();
    for (int64_t o = 0; o < outer; ++o)
      std::memcpy(n.value + o * row + offset, src + o * piece, static_cast<size_t>(piece) * sizeof(float));
    offset += piece;
  }
  return y;
}

void slice_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  float* gx = t.grad_of(t.input(n, 0));
  if (!gx) return;
  const int64_t outer = n.ints[0], len = n.ints[1], inner = n.ints[2], start = n.ints[3];
  const int64_t piece = n.shape.numel() / std::max<int64_t>(outer, 1);
  for (int64_t o = 0; o < outer; ++o) {
    float* dst = gx + (o * len + start) * inner;
    const float* g = n.grad + o * piece;
    for (int64_t k = 0; k < piece; ++k) dst[k] += g[k];
  }
}

void check_inputs(std::span<const Var> xs, const char* op) {
  if (xs.empty()) fail(DN_EINVAL, std::string(op) + " of no tensors");
  for (const Var& x : xs) check_same_tape(xs[0], x, op);
}

}  // namespace

Var sum(Var x) { return sum_all(x, 1.0f); }
Var squared_distance(Var a, Var b) {
  check_same_tape(a, b, "squared_distance");
  if (!(a.shape() == b.shape()))
    fail(DN_EINVAL, "squared_distance: shapes " + a.shape().str() + " and " + b.shape().str() + " differ");
  const Var y = a.tape->record(Shape{}, &squared_distance_backward, {a, b});
  const float *av = a.data(), *bv = b.data();
  a.tape->node(y.id).value[0] = static_cast<float>(block_sum(a.numel(), [av, bv](int64_t i) {
    const float d = av[i] - bv[i];
    return d * d;
  }));
  return y;
}
Var mean(Var x) { return sum_all(x, 1.0f / static_cast<float>(std::max<int64_t>(x.numel(), 1))); }
Var sum(Var x, int axis, bool keepdim) { return sum_axis(x, axis, keepdim, false); }
Var mean(Var x, int axis, bool keepdim) { return sum_axis(x, axis, keepdim, true); }

Var reshape(Var x, const Shape& shape) {
  if (!x.valid()) fail(DN_EINVAL, "reshape of an invalid variable");
  return x.tape->view(x, shape, &view_backward);
}

Var slice(Var x, int axis, int64_t start, int64_t length) {
  if (!x.valid()) fail(DN_EINVAL, "slice of an invalid variable");
  const Shape& xs = x.shape();
  const int a = xs.axis(axis);
  if (start < 0 || length < 0 || start + length > xs[a])
    fail(DN_EINVAL, "slice [" + std::to_string(start) + ", " + std::to_string(start + length) + ") of axis " +
                        std::to_string(a) + " in shape " + xs.str());
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < a; ++i) outer *= xs[i];
  for (int i = a + 1; i < xs.rank(); ++i) inner *= xs[i];
  const int64_t len = xs[a];
  const Var y = x.tape->record(xs.with(a, length), &slice_backward, {x});
  Node& n = x.tape->node(y.id);
  n.ints = {outer, len, inner, start};
  const float* src = x.data();
  const int64_t piece = length * inner;
  for (int64_t o = 0; o < outer; ++o)
    std::memcpy(n.value + o * piece, src + (o * len + start) * inner, static_cast<size_t>(piece) * sizeof(float));
  return y;
}

Var select(Var x, int axis, int64_t index) {
  const int a = x.shape().axis(axis);
  return reshape(slice(x, a, index, 1), x.shape().removed(a));
}

Var concat(std::span<const Var> xs, int axis) {
  check_inputs(xs, "concat");
  const Shape& s0 = xs[0].shape();
  const int a = s0.axis(axis);
  int64_t total = 0;
  for (const Var& x : xs) {
    const Shape& s = x.shape();
    bool ok = s.rank() == s0.rank();
    for (int i = 0; ok && i < s.rank(); ++i) ok = i == a || s[i] == s0[i];
    if (!ok) fail(DN_EINVAL, "concat: shape " + s.str() + " does not match " + s0.str() + " off axis " + std::to_string(a));
    total += s[a];
  }
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < a; ++i) outer *= s0[i];
  for (int i = a + 1; i < s0.rank(); ++i) inner *= s0[i];
  return concat_impl(xs, s0.with(a, total), outer, inner, a, false);
}

Var concat(std::initializer_list<Var> xs, int axis) { return concat(std::span<const Var>(xs.begin(), xs.size()), axis); }

Var stack(std::span<const Var> xs, int axis) {
  check_inputs(xs, "stack");
  const Shape& s0 = xs[0].shape();
  for (const Var& x : xs)
    if (!(x.shape() == s0)) fail(DN_EINVAL, "stack: shape " + x.shape().str() + " differs from " + s0.str());
  const Shape out = s0.inserted(axis, static_cast<int64_t>(xs.size()));
  const int a = axis < 0 ? axis + s0.rank() + 1 : axis;
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < a; ++i) outer *= s0[i];
  for (int i = a; i < s0.rank(); ++i) inner *= s0[i];
  return concat_impl(xs, out, outer, inner, a, true);
}

std::vector<Var> split(Var x, int axis, std::span<const int64_t> sizes) {
  const int a = x.shape().axis(axis);
  int64_t total = 0;
  for (int64_t s : sizes) total += s;
  if (total != x.shape()[a])
    fail(DN_EINVAL, "split sizes add up to " + std::to_string(total) + ", axis has " + std::to_string(x.shape()[a]));
  std::vector<Var> out;
  int64_t start = 0;
  for (int64_t s : sizes) {
    out.push_back(slice(x, a, start, s));
    start += s;
  }
  return out;
}

std::vector<Var> chunk(Var x, int pieces, int axis) {
  const int a = x.shape().axis(axis);
  if (pieces < 1 || x.shape()[a] % pieces != 0)
    fail(DN_EINVAL, "chunk: axis of size " + std::to_string(x.shape()[a]) + " does not split into " +
                        std::to_string(pieces) + " equal pieces");
  const std::vector<int64_t> sizes(static_cast<size_t>(pieces), x.shape()[a] / pieces);
  return split(x, a, sizes);
}

}  // namespace dn::nn
