// Values and finite-difference gradients of the elementwise, reduction, shape and dense ops.
#include <cmath>

#include "gradcheck.h"
#include "nn/threads.h"

using namespace dn;
using namespace dn::nn;
using dn::nn::test::check_gradients;
using dn::nn::test::random_param;

namespace {

// Values in [lo, hi] but at least `gap` away from `kink` (ReLU, clamp), so finite differences stay on one side.
std::unique_ptr<Parameter> param_away_from(const Shape& s, Rng& rng, double lo, double hi, double kink, double gap) {
  auto p = random_param(s, rng, lo, hi);
  for (float& v : p->value.span())
    if (std::abs(v - kink) < gap) v = static_cast<float>(v < kink ? kink - gap : kink + gap);
  return p;
}

}  // namespace

TEST_CASE("unary ops match their definitions") {
  Tape t;
  const Var x = t.constant(Shape{5}, std::vector<float>{-2.0f, -0.5f, 0.0f, 0.5f, 25.0f});
  const float* e = elu(x).data();
  CHECK(e[0] == doctest::Approx(std::expm1(-2.0)));
  CHECK(e[4] == 25.0f);
  const float* sp = softplus(x).data();
  CHECK(sp[1] == doctest::Approx(std::log1p(std::exp(-0.5))));
  CHECK(sp[4] == 25.0f);  // linear above the threshold 20, as PyTorch
  // The vectorised form max(x, 0) + log(1 + e^-|x|) against log1p(e^x) in double, from far below 0 to the
  // threshold, within 1e-7 absolute and 1e-6 relative.
  std::vector<float> grid;
  for (int i = 0; i <= 4000; ++i) grid.push_back(-30.0f + 0.0125f * static_cast<float>(i));
  const Var xs = t.constant(Shape{static_cast<int64_t>(grid.size())}, grid);
  const float* spg = softplus(xs).data();
  for (size_t i = 0; i < grid.size(); ++i) {
    const double want = grid[i] > 20.0f ? grid[i] : std::log1p(std::exp(static_cast<double>(grid[i])));
    CHECK(std::abs(spg[i] - want) <= 1e-7 + 1e-6 * want);
  }
  const float* r = relu(x).data();
  CHECK(r[0] == 0.0f);
  CHECK(r[3] == 0.5f);
  const float* c = clamp(x, -1.0f, 1.0f).data();
  CHECK(c[0] == -1.0f);
  CHECK(c[4] == 1.0f);
  CHECK(sigmoid(x).data()[2] == 0.5f);
}

TEST_CASE("vectorised activations: elu exact above 0 and within 1e-7 of expm1 below, tanh and sigmoid, across blocks") {
  std::vector<float> values;
  for (int i = 0; i < 40000; ++i) values.push_back(-30.0f + 60.0f * static_cast<float>(i) / 40000.0f);  // > one block
  values.push_back(-1e-30f);
  values.push_back(0.0f);
  Tape t;
  const Var x = t.constant(Shape{static_cast<int64_t>(values.size())}, values);
  const float* e = elu(x).data();
  const float* e2 = elu(x, 2.0f).data();
  double worst = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    const float v = values[i];
    if (v > 0) {
      CHECK(e[i] == v);
      CHECK(e2[i] == v);
    } else {
      worst = std::max(worst, std::abs(e[i] - std::expm1(static_cast<double>(v))));
      CHECK(e2[i] == doctest::Approx(2.0 * std::expm1(static_cast<double>(v))).epsilon(1e-6));
    }
  }
  CHECK(worst <= 1e-7);
  // tanh and sigmoid run on Eigen's vectorised kernels too: within a few float ulp of the definitions.
  const float* th = tanh(x).data();
  const float* sg = sigmoid(x).data();
  double worst_tanh = 0, worst_sigmoid = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    worst_tanh = std::max(worst_tanh, std::abs(th[i] - std::tanh(static_cast<double>(values[i]))));
    worst_sigmoid = std::max(worst_sigmoid, std::abs(sg[i] - 1.0 / (1.0 + std::exp(-static_cast<double>(values[i])))));
  }
  CHECK(worst_tanh <= 5e-7);
  CHECK(worst_sigmoid <= 5e-7);
}

TEST_CASE("gradients of smooth unary ops") {
  Rng rng(1);
  auto x = random_param(Shape{3, 4}, rng, -2.0, 2.0, "x");
  auto pos = random_param(Shape{3, 4}, rng, 0.5, 2.0, "pos");
  auto unit = random_param(Shape{3, 4}, rng, -0.8, 0.8, "unit");
  using Fn = Var (*)(Var);
  for (Fn fn : {static_cast<Fn>(&tanh), static_cast<Fn>(&sigmoid), static_cast<Fn>(&softplus), static_cast<Fn>(&exp),
                static_cast<Fn>(&square), static_cast<Fn>(&neg)}) {
    check_gradients({x.get()}, [&](Tape& t) { return fn(t.param(*x)); });
  }
  check_gradients({x.get()}, [&](Tape& t) { return elu(t.param(*x), 1.3f); }, {.eps = 1e-3, .rtol = 1e-2, .atol = 3e-3});
  check_gradients({pos.get()}, [&](Tape& t) { return log(t.param(*pos)); });
  check_gradients({pos.get()}, [&](Tape& t) { return sqrt(t.param(*pos)); });
  check_gradients({unit.get()}, [&](Tape& t) { return atanh(t.param(*unit)); });
  check_gradients({x.get()}, [&](Tape& t) { return add(mul(t.param(*x), 3.0f), -1.5f); });
}

TEST_CASE("gradients of kinked ops away from the kinks") {
  Rng rng(2);
  auto x = param_away_from(Shape{4, 5}, rng, -2.0, 2.0, 0.0, 0.05);
  check_gradients({x.get()}, [&](Tape& t) { return relu(t.param(*x)); });
  auto y = param_away_from(Shape{4, 5}, rng, -2.0, 2.0, 0.7, 0.05);
  check_gradients({y.get()}, [&](Tape& t) { return clamp_min(t.param(*y), 0.7f); });
  auto z = param_away_from(Shape{4, 5}, rng, -2.0, 2.0, -0.5, 0.05);
  for (float& v : z->value.span())
    if (std::abs(v - 0.5f) < 0.05f) v = 0.6f;
  check_gradients({z.get()}, [&](Tape& t) { return clamp(t.param(*z), -0.5f, 0.5f); });
}

TEST_CASE("broadcasting binary ops: values and gradients") {
  Tape t;
  const Var a = t.constant(Shape{2, 3}, std::vector<float>{1, 2, 3, 4, 5, 6});
  const Var b = t.constant(Shape{3}, std::vector<float>{10, 20, 30});
  const Var c = t.constant(Shape{2, 1}, std::vector<float>{-1, 1});
  const Var s = a + b;
  CHECK(s.shape() == Shape{2, 3});
  CHECK(s.data()[5] == 36.0f);
  const Var m = b * c;  // [3] x [2, 1] -> [2, 3]
  CHECK(m.shape() == Shape{2, 3});
  CHECK(m.data()[0] == -10.0f);
  CHECK(m.data()[4] == 20.0f);
  CHECK_THROWS_AS(a + t.constant(Shape{2}, std::vector<float>{1, 2}), dn::Error);

  Rng rng(3);
  auto pa = random_param(Shape{2, 3, 4}, rng, -1.0, 1.0, "a");
  auto pb = random_param(Shape{3, 1}, rng, 0.5, 1.5, "b");
  auto pc = random_param(Shape{4}, rng, 0.5, 1.5, "c");
  const std::vector<Parameter*> all{pa.get(), pb.get(), pc.get()};
  check_gradients(all, [&](Tape& t) { return (t.param(*pa) + t.param(*pb)) * t.param(*pc); });
  check_gradients(all, [&](Tape& t) { return (t.param(*pa) - t.param(*pc)) / t.param(*pb); });
  check_gradients({pa.get()}, [&](Tape& t) { return t.param(*pa) * t.param(*pa); });  // same node twice
  auto pd = param_away_from(Shape{2, 3, 4}, rng, -1.0, 1.0, 0.0, 0.0);
  for (int64_t i = 0; i < pd->value.numel(); ++i)
    if (std::abs(pd->value[i] - pa->value[i]) < 0.05f) pd->value[i] = pa->value[i] + 0.1f;
  check_gradients({pa.get(), pd.get()}, [&](Tape& t) { return maximum(t.param(*pa), t.param(*pd)); });
}

TEST_CASE("reductions: values and gradients") {
  Tape t;
  const Var x = t.constant(Shape{2, 3}, std::vector<float>{1, 2, 3, 4, 5, 6});
  CHECK(sum(x).item() == 21.0f);
  CHECK(mean(x).item() == 3.5f);
  const Var s0 = sum(x, 0);
  CHECK(s0.shape() == Shape{3});
  CHECK(s0.data()[2] == 9.0f);
  const Var m1 = mean(x, -1, true);
  CHECK(m1.shape() == Shape{2, 1});
  CHECK(m1.data()[1] == 5.0f);

  Rng rng(4);
  auto p = random_param(Shape{2, 3, 4}, rng);
  check_gradients({p.get()}, [&](Tape& t) { return sum(t.param(*p)); });
  check_gradients({p.get()}, [&](Tape& t) { return mean(t.param(*p)); });
  for (int axis = 0; axis < 3; ++axis) {
    check_gradients({p.get()}, [&](Tape& t) { return sum(t.param(*p), axis); });
    check_gradients({p.get()}, [&](Tape& t) { return mean(t.param(*p), axis, true); });
  }
}

TEST_CASE("shape ops: values and gradients") {
  Tape t;
  const Var x = t.constant(Shape{2, 3}, std::vector<float>{1, 2, 3, 4, 5, 6});
  const Var sl = slice(x, 1, 1, 2);
  CHECK(sl.shape() == Shape{2, 2});
  CHECK(sl.data()[0] == 2.0f);
  CHECK(sl.data()[3] == 6.0f);
  const Var cat = concat({x, sl}, 1);
  CHECK(cat.shape() == Shape{2, 5});
  CHECK(cat.data()[4] == 3.0f);
  CHECK(cat.data()[5] == 4.0f);
  const Var st = stack(std::vector<Var>{x, x}, 1);
  CHECK(st.shape() == Shape{2, 2, 3});
  CHECK(st.data()[3] == 1.0f);
  const Var row = select(x, 0, 1);
  CHECK(row.shape() == Shape{3});
  CHECK(row.data()[0] == 4.0f);
  const auto parts = chunk(x, 3, 1);
  CHECK(parts.size() == 3);
  CHECK(parts[2].data()[1] == 6.0f);
  CHECK(reshape(x, Shape{3, 2}).data() == x.data());  // a view
  CHECK_THROWS_AS(reshape(x, Shape{4}), dn::Error);
  CHECK_THROWS_AS(slice(x, 1, 2, 2), dn::Error);

  Rng rng(5);
  auto a = random_param(Shape{2, 3, 4}, rng, -1, 1, "a");
  auto b = random_param(Shape{2, 1, 4}, rng, -1, 1, "b");
  check_gradients({a.get(), b.get()}, [&](Tape& t) { return concat({t.param(*a), t.param(*b), t.param(*a)}, 1); });
  check_gradients({a.get()}, [&](Tape& t) { return slice(t.param(*a), 2, 1, 2); });
  check_gradients({a.get()}, [&](Tape& t) { return select(t.param(*a), 1, 2); });
  check_gradients({a.get()}, [&](Tape& t) { return square(reshape(t.param(*a), Shape{6, 4})); });
  check_gradients({a.get()}, [&](Tape& t) {
    const auto p = split(t.param(*a), 1, std::vector<int64_t>{1, 2});
    return concat({p[1] * 2.0f, p[0]}, 1);
  });
  check_gradients({a.get(), b.get()}, [&](Tape& t) {
    const Var s = select(t.param(*b), 1, 0);
    return stack(std::vector<Var>{select(t.param(*a), 1, 0), s, s * s}, 0);
  });
}

TEST_CASE("matmul and linear: values and gradients") {
  Tape t;
  const Var a = t.constant(Shape{2, 3}, std::vector<float>{1, 2, 3, 4, 5, 6});
  const Var b = t.constant(Shape{3, 1}, std::vector<float>{1, 0, -1});
  const Var ab = matmul(a, b);
  CHECK(ab.shape() == Shape{2, 1});
  CHECK(ab.data()[0] == -2.0f);
  CHECK(ab.data()[1] == -2.0f);
  const Var w = t.constant(Shape{2, 3}, std::vector<float>{1, 0, 0, 0, 1, 1});
  const Var bias = t.constant(Shape{2}, std::vector<float>{0.5f, -0.5f});
  const Var y = linear(a, w, bias);
  CHECK(y.shape() == Shape{2, 2});
  CHECK(y.data()[0] == 1.5f);
  CHECK(y.data()[3] == 10.5f);
  CHECK_THROWS_AS(matmul(a, a), dn::Error);

  Rng rng(6);
  auto pa = random_param(Shape{3, 4}, rng, -1, 1, "a");
  auto pb = random_param(Shape{4, 2}, rng, -1, 1, "b");
  check_gradients({pa.get(), pb.get()}, [&](Tape& t) { return matmul(t.param(*pa), t.param(*pb)); });
  auto x = random_param(Shape{2, 3, 4}, rng, -1, 1, "x");
  auto pw = random_param(Shape{5, 4}, rng, -1, 1, "w");
  auto pbias = random_param(Shape{5}, rng, -1, 1, "bias");
  check_gradients({x.get(), pw.get(), pbias.get()},
                  [&](Tape& t) { return linear(t.param(*x), t.param(*pw), t.param(*pbias)); });
  check_gradients({x.get(), pw.get()}, [&](Tape& t) { return linear(t.param(*x), t.param(*pw), Var{}); });
}

TEST_CASE("linear with a fused activation: the unfused values bitwise, and gradients") {
  Rng rng(16);
  auto x = random_param(Shape{6, 4}, rng, -1.5, 1.5, "x");
  auto w = random_param(Shape{5, 4}, rng, -1, 1, "w");
  auto b = random_param(Shape{5}, rng, -1, 1, "b");
  for (const Activation act : {Activation::relu, Activation::elu}) {
    CAPTURE(static_cast<int>(act));
    Tape fused_tape, plain_tape;
    const Var fused = linear(fused_tape.param(*x), fused_tape.param(*w), fused_tape.param(*b), act);
    const Var pre = linear(plain_tape.param(*x), plain_tape.param(*w), plain_tape.param(*b));
    const Var plain = act == Activation::relu ? relu(pre) : elu(pre);
    int negative = 0;
    for (int64_t i = 0; i < fused.numel(); ++i) {
      CHECK(fused.data()[i] == plain.data()[i]);
      negative += pre.data()[i] < 0.0f;
    }
    CHECK(negative > 3);  // both branches of the activation are exercised
    // Same parameter gradients as the unfused pair, bit for bit.
    std::vector<std::vector<float>> grads;
    for (Tape* t : {&fused_tape, &plain_tape}) {
      for (Parameter* p : {x.get(), w.get(), b.get()}) p->grad.fill(0.0f);
      t->backward(sum(square(t == &fused_tape ? fused : plain)));
      for (Parameter* p : {x.get(), w.get(), b.get()}) grads.emplace_back(p->grad.data(), p->grad.data() + p->grad.numel());
    }
    for (int k = 0; k < 3; ++k) CHECK(grads[static_cast<size_t>(k)] == grads[static_cast<size_t>(k + 3)]);
    check_gradients({x.get(), w.get(), b.get()},
                    [&](Tape& t) { return linear(t.param(*x), t.param(*w), t.param(*b), act); });
  }
  Tape t;
  const Var img = t.constant(Shape{1, 1, 3, 3}, std::vector<float>(9, 1.0f));
  const Var k = t.constant(Shape{1, 1, 2, 2}, std::vector<float>(4, 1.0f));
  CHECK_THROWS_AS(conv2d(img, k, Var{}, 1, Activation::elu), dn::Error);
}

TEST_CASE("squared_distance: sum(square(a - b)) bit for bit, and gradients") {
  Rng rng(17);
  auto a = random_param(Shape{3, 2, 5}, rng, -1, 1, "a");
  auto b = random_param(Shape{3, 2, 5}, rng, -1, 1, "b");
  Tape t;
  const Var fused = squared_distance(t.param(*a), t.param(*b));
  const Var plain = sum(square(t.param(*a) - t.param(*b)));
  CHECK(fused.shape() == Shape{});
  CHECK(fused.item() == plain.item());
  double expected = 0;
  for (int64_t i = 0; i < a->value.numel(); ++i) expected += std::pow(a->value.data()[i] - b->value.data()[i], 2);
  CHECK(fused.item() == doctest::Approx(expected).epsilon(1e-6));
  check_gradients({a.get(), b.get()}, [&](Tape& t) { return squared_distance(t.param(*a), t.param(*b)); });
  CHECK_THROWS_AS(squared_distance(t.param(*a), reshape(t.param(*b), Shape{6, 5})), dn::Error);
}

TEST_CASE("channel_norm: LayerNorm over axis 1 by its definition, and gradients") {
  Rng rng(23);
  auto x = random_param(Shape{2, 5, 3, 4}, rng, -2, 2, "x");
  auto gain = random_param(Shape{5}, rng, 0.5, 1.5, "gain");
  auto bias = random_param(Shape{5}, rng, -0.5, 0.5, "bias");
  Tape t;
  const float eps = 1e-3f;
  const Var y = channel_norm(t.param(*x), t.param(*gain), t.param(*bias), eps);
  REQUIRE(y.shape() == x->value.shape());
  double worst = 0;
  for (int64_t b = 0; b < 2; ++b)
    for (int64_t p = 0; p < 12; ++p) {
      double mu = 0, var = 0;
      for (int64_t c = 0; c < 5; ++c) mu += x->value[(b * 5 + c) * 12 + p] / 5.0;
      for (int64_t c = 0; c < 5; ++c) var += std::pow(x->value[(b * 5 + c) * 12 + p] - mu, 2) / 5.0;
      for (int64_t c = 0; c < 5; ++c) {
        const int64_t i = (b * 5 + c) * 12 + p;
        const double expected = (x->value[i] - mu) / std::sqrt(var + eps) * gain->value[c] + bias->value[c];
        worst = std::max(worst, std::abs(expected - y.data()[i]));
      }
    }
  CHECK(worst < 1e-5);
  // The composite of tested ops gives the same values.
  const Var px = t.param(*x);
  const Var centred = px - mean(px, 1, true);
  const Var composite = centred / sqrt(mean(square(centred), 1, true) + eps) * reshape(t.param(*gain), Shape{1, 5, 1, 1}) +
                        reshape(t.param(*bias), Shape{1, 5, 1, 1});
  for (int64_t i = 0; i < y.numel(); ++i) CHECK(y.data()[i] == doctest::Approx(composite.data()[i]).epsilon(1e-5));
  check_gradients({x.get(), gain.get(), bias.get()},
                  [&](Tape& t) { return channel_norm(t.param(*x), t.param(*gain), t.param(*bias), eps); });
  // [N, C]: the features of a Linear layer.
  auto h = random_param(Shape{3, 6}, rng, -2, 2, "h");
  auto g6 = random_param(Shape{6}, rng, 0.5, 1.5, "g6");
  auto b6 = random_param(Shape{6}, rng, -0.5, 0.5, "b6");
  check_gradients({h.get(), g6.get(), b6.get()}, [&](Tape& t) { return channel_norm(t.param(*h), t.param(*g6), t.param(*b6)); });
  CHECK_THROWS_AS(channel_norm(t.param(*x), t.param(*g6), t.param(*b6)), dn::Error);
}

namespace {

// FRN + TLU as the chain of elementwise ops it replaces (PI-SAC's first form).
Var frn_composite(Var x, Var gamma, Var beta, Var tau, float eps) {
  const Shape per_channel{1, x.shape()[1], 1, 1};
  const Var nu2 = mean(mean(square(x), 3, true), 2, true);
  const Var y = x / sqrt(nu2 + eps) * reshape(gamma, per_channel) + reshape(beta, per_channel);
  return maximum(y, reshape(tau, per_channel));
}

Var batch_norm_composite(Var x, Var gamma, Var beta, float eps) {
  const int64_t C = x.shape()[1];
  const Var centred = x - mean(x, 0, true);
  return centred / sqrt(mean(square(centred), 0, true) + eps) * reshape(gamma, Shape{1, C}) + reshape(beta, Shape{1, C});
}

// Analytic gradients of sum(f * R) for each parameter, R fixed.
std::vector<Tensor> weighted_grads(const std::vector<Parameter*>& ps, const std::function<Var(Tape&)>& f) {
  Tape t;
  const Var y = f(t);
  Rng rng(5);
  const Tensor w = dn::nn::test::random_tensor(y.shape(), rng);
  for (Parameter* p : ps) p->grad.fill(0.0f);
  t.backward(sum(y * t.constant(w)));
  std::vector<Tensor> out;
  for (Parameter* p : ps) out.push_back(p->grad);
  return out;
}

}  // namespace

TEST_CASE("filter_response_norm: FRN + TLU by its definition, the composite's values and gradients, finite differences") {
  Rng rng(31);
  // |x| >= 0.3 and beta, tau near 0: gamma x_hat + beta stays away from tau under the finite differences
  auto x = random_param(Shape{2, 3, 4, 5}, rng, -2, 2, "x");
  for (float& v : x->value.span())
    if (std::abs(v) < 0.3f) v = v < 0 ? -0.3f : 0.3f;
  auto gamma = random_param(Shape{3}, rng, 0.8, 1.2, "gamma");
  auto beta = random_param(Shape{3}, rng, -0.02, 0.02, "beta");
  auto tau = random_param(Shape{3}, rng, -0.02, 0.02, "tau");
  const float eps = 1e-6f;
  Tape t;
  const Var y = filter_response_norm(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau), eps);
  REQUIRE(y.shape() == x->value.shape());
  double worst = 0;
  int cut = 0;
  for (int64_t plane = 0; plane < 6; ++plane) {
    const int64_t c = plane % 3;
    double nu2 = 0;
    for (int64_t i = 0; i < 20; ++i) nu2 += std::pow(x->value[plane * 20 + i], 2) / 20.0;
    for (int64_t i = 0; i < 20; ++i) {
      const double v = gamma->value[c] * x->value[plane * 20 + i] / std::sqrt(nu2 + eps) + beta->value[c];
      cut += v < tau->value[c];
      worst = std::max(worst, std::abs(std::max(v, static_cast<double>(tau->value[c])) - y.data()[plane * 20 + i]));
    }
  }
  CHECK(worst < 1e-6);
  CHECK(cut > 10);  // the TLU cuts about half
  const Var composite = frn_composite(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau), eps);
  for (int64_t i = 0; i < y.numel(); ++i) CHECK(y.data()[i] == doctest::Approx(composite.data()[i]).epsilon(1e-6));
  const std::vector<Parameter*> ps{x.get(), gamma.get(), beta.get(), tau.get()};
  const auto fused = weighted_grads(ps, [&](Tape& t) { return filter_response_norm(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau), eps); });
  const auto chain = weighted_grads(ps, [&](Tape& t) { return frn_composite(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau), eps); });
  for (size_t k = 0; k < ps.size(); ++k)
    for (int64_t i = 0; i < ps[k]->value.numel(); ++i)
      CHECK(fused[k][i] == doctest::Approx(chain[k][i]).epsilon(1e-5).scale(1.0));
  check_gradients(ps, [&](Tape& t) { return filter_response_norm(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau), eps); });
  // A gradient added to one already there (x feeds two consumers) and inputs that need none.
  check_gradients({x.get()}, [&](Tape& t) {
    const Var px = t.param(*x);
    return filter_response_norm(px, t.constant(gamma->value), t.constant(beta->value), t.constant(tau->value), eps) + px * 0.5f;
  });
  CHECK_THROWS_AS(filter_response_norm(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*x), eps), dn::Error);
}

TEST_CASE("filter_response_norm: the same bits on 1 and 2 threads (planes split over threads)") {
  Rng rng(37);
  auto x = random_param(Shape{4, 8, 96, 96}, rng, -2, 2, "x");  // above the parallel grain
  auto gamma = random_param(Shape{8}, rng, 0.5, 1.5, "gamma");
  auto beta = random_param(Shape{8}, rng, -0.5, 0.5, "beta");
  auto tau = random_param(Shape{8}, rng, -0.5, 0.5, "tau");
  std::vector<std::vector<float>> runs;
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    const std::vector<Parameter*> ps{x.get(), gamma.get(), beta.get(), tau.get()};
    Tape t;
    const Var y = filter_response_norm(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau));
    std::vector<float> r(y.data(), y.data() + y.numel());
    for (const Tensor& g : weighted_grads(ps, [&](Tape& t) { return filter_response_norm(t.param(*x), t.param(*gamma), t.param(*beta), t.param(*tau)); }))
      r.insert(r.end(), g.data(), g.data() + g.numel());
    runs.push_back(std::move(r));
  }
  set_num_threads(1);
  CHECK(runs[0] == runs[1]);
}

TEST_CASE("batch_norm: the composite's values and gradients, finite differences") {
  Rng rng(41);
  auto x = random_param(Shape{6, 4}, rng, -2, 2, "x");
  auto gamma = random_param(Shape{4}, rng, 0.5, 1.5, "gamma");
  auto beta = random_param(Shape{4}, rng, -0.5, 0.5, "beta");
  const float eps = 1e-3f;
  Tape t;
  const Var y = batch_norm(t.param(*x), t.param(*gamma), t.param(*beta), eps);
  const Var composite = batch_norm_composite(t.param(*x), t.param(*gamma), t.param(*beta), eps);
  REQUIRE(y.shape() == x->value.shape());
  for (int64_t i = 0; i < y.numel(); ++i) CHECK(y.data()[i] == doctest::Approx(composite.data()[i]).epsilon(1e-5));
  const std::vector<Parameter*> ps{x.get(), gamma.get(), beta.get()};
  const auto fused = weighted_grads(ps, [&](Tape& t) { return batch_norm(t.param(*x), t.param(*gamma), t.param(*beta), eps); });
  const auto chain = weighted_grads(ps, [&](Tape& t) { return batch_norm_composite(t.param(*x), t.param(*gamma), t.param(*beta), eps); });
  for (size_t k = 0; k < ps.size(); ++k)
    for (int64_t i = 0; i < ps[k]->value.numel(); ++i)
      CHECK(fused[k][i] == doctest::Approx(chain[k][i]).epsilon(1e-4).scale(1e-3));
  check_gradients(ps, [&](Tape& t) { return batch_norm(t.param(*x), t.param(*gamma), t.param(*beta), eps); });
  check_gradients({x.get()}, [&](Tape& t) {
    const Var px = t.param(*x);
    return batch_norm(px, t.constant(gamma->value), t.constant(beta->value), eps) * px;
  });
  CHECK_THROWS_AS(batch_norm(t.param(*x), t.param(*beta), t.param(*x), eps), dn::Error);
}
