// Elementwise ops: unary ones by a functor giving value and local derivative, binary ones by
// NumPy broadcasting over up to five dimensions.
#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "nn/activation_kernels.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace dn::nn {

namespace {

// ---- unary ----
// Each functor: value f(x; a, b) and derivative d(x, y = f(x); a, b).
struct Relu {
  static float f(float x, float, float) { return x > 0.0f ? x : 0.0f; }
  static float d(float x, float, float, float) { return x > 0.0f ? 1.0f : 0.0f; }
};
struct Elu {  // the forward is elu_inplace (vectorised); elu() records it with this backward
  static float d(float x, float y, float a, float) { return x > 0.0f ? 1.0f : y + a; }
};
struct Tanh {  // forward: tanh_inplace
  static float d(float, float y, float, float) { return 1.0f - y * y; }
};
struct Sigmoid {  // forward: sigmoid_inplace
  static float d(float, float y, float, float) { return y * (1.0f - y); }
};
struct Softplus {  // forward: softplus_inplace
  static float d(float x, float, float, float) { return x > 20.0f ? 1.0f : 1.0f / (1.0f + std::exp(-x)); }
};
struct Exp {
  static float f(float x, float, float) { return std::exp(x); }
  static float d(float, float y, float, float) { return y; }
};
struct Log {
  static float f(float x, float, float) { return std::log(x); }
  static float d(float x, float, float, float) { return 1.0f / x; }
};
struct Square {
  static float f(float x, float, float) { return x * x; }
  static float d(float x, float, float, float) { return 2.0f * x; }
};
struct Sqrt {
  static float f(float x, float, float) { return std::sqrt(x); }
  static float d(float, float y, float, float) { return 0.5f / y; }
};
struct Atanh {
  static float f(float x, float, float) { return std::atanh(x); }
  static float d(float x, float, float, float) { return 1.0f / (1.0f - x * x); }
};
struct Clamp {
  static float f(float x, float lo, float hi) { return std::min(std::max(x, lo), hi); }
  static float d(float x, float, float lo, float hi) { return x >= lo && x <= hi ? 1.0f : 0.0f; }
};
struct AddScalar {
  static float f(float x, float c, float) { return x + c; }
  static float d(float, float, float, float) { return 1.0f; }
};
struct MulScalar {
  static float f(float x, float c, float) { return x * c; }
  static float d(float, float, float c, float) { return c; }
};

template <class F>
void unary_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  bool fresh = false;
  float* gx = t.grad_of(t.input(n, 0), &fresh);
  if (!gx) return;
  const float* x = t.node(t.input(n, 0)).value;
  const float* y = n.value;
  const float* g = n.grad;
  const float a = n.floats[0], b = n.floats[1];
  const int64_t count = n.shape.numel();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
  for (int64_t i = 0; i < count; ++i) gx[i] = (fresh ? 0.0f : gx[i]) + g[i] * F::d(x[i], y[i], a, b);
}

template <class F>
Var unary(Var x, float a = 0.0f, float b = 0.0f) {
  if (!x.valid()) fail(DN_EINVAL, "elementwise op on an invalid variable");
  Tape& t = *x.tape;
  const Var y = t.record(x.shape(), &unary_backward<F>, {x});
  Node& n = t.node(y.id);
  n.floats = {a, b};
  const float* xv = x.data();
  float* yv = n.value;
  const int64_t count = n.shape.numel();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
  for (int64_t i = 0; i < count; ++i) yv[i] = F::f(xv[i], a, b);
  return y;
}

// A unary op whose forward is an in-place kernel over the whole array (activation_kernels.h).
template <class F, class Kernel>
Var unary_vectorised(Var x, Kernel kernel, float a = 0.0f) {
  if (!x.valid()) fail(DN_EINVAL, "elementwise op on an invalid variable");
  Tape& t = *x.tape;
  const Var y = t.record(x.shape(), &unary_backward<F>, {x});
  Node& n = t.node(y.id);
  n.floats = {a, 0.0f};
  const int64_t count = n.shape.numel();
  std::copy(x.data(), x.data() + count, n.value);
  kernel(n.value, count);
  return y;
}

// ---- binary with broadcasting ----
struct Broadcast {
  std::array<int64_t, kMaxRank> out{}, sa{}, sb{};
  Shape shape;
  bool same = false;
};

Broadcast broadcast(const Shape& a, const Shape& b, const char* op) {
  Broadcast bc;
  const int r = std::max(a.rank(), b.rank());
  std::array<int64_t, kMaxRank> da{}, db{}, dims{};
  for (int i = 0; i < kMaxRank; ++i) {
    const int ia = i - (kMaxRank - a.rank()), ib = i - (kMaxRank - b.rank());
    da[i] = ia >= 0 ? a[ia] : 1;
    db[i] = ib >= 0 ? b[ib] : 1;
    if (da[i] != db[i] && da[i] != 1 && db[i] != 1)
      fail(DN_EINVAL, std::string(op) + ": shapes " + a.str() + " and " + b.str() + " do not broadcast");
    bc.out[i] = da[i] == 1 ? db[i] : da[i];
  }
  int64_t stride_a = 1, stride_b = 1;
  for (int i = kMaxRank - 1; i >= 0; --i) {
    bc.sa[i] = da[i] == 1 ? 0 : stride_a;
    bc.sb[i] = db[i] == 1 ? 0 : stride_b;
    stride_a *= da[i];
    stride_b *= db[i];
  }
  for (int i = 0; i < r; ++i) dims[i] = bc.out[kMaxRank - r + i];
  bc.shape = Shape::of(std::span<const int64_t>(dims.data(), r));
  bc.same = a == b;
  return bc;
}

// Calls fn(out_index, a_index, b_index) in output order.
template <class Fn>
void for_each_broadcast(const Broadcast& bc, Fn&& fn) {
  const auto& o = bc.out;
  int64_t k = 0;
  for (int64_t i0 = 0; i0 < o[0]; ++i0)
    for (int64_t i1 = 0; i1 < o[1]; ++i1)
      for (int64_t i2 = 0; i2 < o[2]; ++i2)
        for (int64_t i3 = 0; i3 < o[3]; ++i3) {
          const int64_t a0 = i0 * bc.sa[0] + i1 * bc.sa[1] + i2 * bc.sa[2] + i3 * bc.sa[3];
          const int64_t b0 = i0 * bc.sb[0] + i1 * bc.sb[1] + i2 * bc.sb[2] + i3 * bc.sb[3];
          for (int64_t i4 = 0; i4 < o[4]; ++i4) fn(k++, a0 + i4 * bc.sa[4], b0 + i4 * bc.sb[4]);
        }
}

struct Add {
  static float f(float a, float b) { return a + b; }
  static float da(float, float, float) { return 1.0f; }
  static float db(float, float, float) { return 1.0f; }
};
struct Sub {
  static float f(float a, float b) { return a - b; }
  static float da(float, float, float) { return 1.0f; }
  static float db(float, float, float) { return -1.0f; }
};
struct Mul {
  static float f(float a, float b) { return a * b; }
  static float da(float, float b, float) { return b; }
  static float db(float a, float, float) { return a; }
};
struct Div {
  static float f(float a, float b) { return a / b; }
  static float da(float, float b, float) { return 1.0f / b; }
  static float db(float, float b, float y) { return -y / b; }
};
struct Max {
  static float f(float a, float b) { return a >= b ? a : b; }
  static float da(float a, float b, float) { return a >= b ? 1.0f : 0.0f; }
  static float db(float a, float b, float) { return a >= b ? 0.0f : 1.0f; }
};

template <class F>
void binary_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ia = t.input(n, 0), ib = t.input(n, 1);
  const Node &na = t.node(ia), &nb = t.node(ib);
  const float *a = na.value, *b = nb.value, *y = n.value, *g = n.grad;
  const Broadcast bc = broadcast(na.shape, nb.shape, "binary op");
  if (bc.same && ia != ib) {  // one pass writes each gradient whole: fresh buffers need no zeroing
    bool fa = false, fb = false;
    float* ga = t.grad_of(ia, &fa);
    float* gb = t.grad_of(ib, &fb);
    const int64_t count = n.shape.numel();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
    for (int64_t i = 0; i < count; ++i) {
      if (ga) ga[i] = (fa ? 0.0f : ga[i]) + g[i] * F::da(a[i], b[i], y[i]);
      if (gb) gb[i] = (fb ? 0.0f : gb[i]) + g[i] * F::db(a[i], b[i], y[i]);
    }
    return;
  }
  float* ga = t.grad_of(ia);
  float* gb = ia == ib ? ga : t.grad_of(ib);
  for_each_broadcast(bc, [&](int64_t k, int64_t i, int64_t j) {
    if (ga) ga[i] += g[k] * F::da(a[i], b[j], y[k]);
    if (gb) gb[j] += g[k] * F::db(a[i], b[j], y[k]);
  });
}

template <class F>
Var binary(Var a, Var b, const char* op) {
  check_same_tape(a, b, op);
  const Broadcast bc = broadcast(a.shape(), b.shape(), op);
  const Var y = a.tape->record(bc.shape, &binary_backward<F>, {a, b});
  const float *av = a.data(), *bv = b.data();
  float* yv = a.tape->node(y.id).value;
  if (bc.same) {
    const int64_t count = bc.shape.numel();
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
    for (int64_t i = 0; i < count; ++i) yv[i] = F::f(av[i], bv[i]);
  } else {
    for_each_broadcast(bc, [&](int64_t k, int64_t i, int64_t j) { yv[k] = F::f(av[i], bv[j]); });
  }
  return y;
}

}  // namespace

Var relu(Var x) { return unary<Relu>(x); }
Var elu(Var x, float alpha) {
  return unary_vectorised<Elu>(x, [alpha](float* v, int64_t count) { elu_inplace(v, count, alpha); }, alpha);
}
Var tanh(Var x) { return unary_vectorised<Tanh>(x, &tanh_inplace); }
Var sigmoid(Var x) { return unary_vectorised<Sigmoid>(x, &sigmoid_inplace); }
Var softplus(Var x) { return unary_vectorised<Softplus>(x, &softplus_inplace); }
Var exp(Var x) { return unary<Exp>(x); }
Var log(Var x) { return unary<Log>(x); }
Var square(Var x) { return unary<Square>(x); }
Var sqrt(Var x) { return unary<Sqrt>(x); }
Var atanh(Var x) { return unary<Atanh>(x); }
Var neg(Var x) { return unary<MulScalar>(x, -1.0f); }
Var clamp(Var x, float lo, float hi) { return unary<Clamp>(x, lo, hi); }
Var clamp_min(Var x, float lo) { return unary<Clamp>(x, lo, INFINITY); }
Var add(Var x, float c) { return unary<AddScalar>(x, c); }
Var mul(Var x, float c) { return unary<MulScalar>(x, c); }

Var add(Var a, Var b) { return binary<Add>(a, b, "add"); }
Var sub(Var a, Var b) { return binary<Sub>(a, b, "sub"); }
Var mul(Var a, Var b) { return binary<Mul>(a, b, "mul"); }
Var div(Var a, Var b) { return binary<Div>(a, b, "div"); }
Var maximum(Var a, Var b) { return binary<Max>(a, b, "maximum"); }

}  // namespace dn::nn
