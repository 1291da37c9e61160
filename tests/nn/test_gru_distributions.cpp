// GRU cell against its definition and finite differences; Gaussian sampling, log-prob, KL; tanh-Normal.
#include <cmath>
#include <numbers>

#include "gradcheck.h"
#include "nn/distributions.h"
#include "nn/modules.h"

using namespace dn;
using namespace dn::nn;
using dn::nn::test::check_gradients;
using dn::nn::test::random_param;

TEST_CASE("GRU cell follows PyTorch's gate convention") {
  Rng rng(1);
  const GRUCell cell(2, 3, rng);
  const float x[2] = {0.3f, -0.7f}, h[3] = {0.1f, 0.5f, -0.2f};
  Tape t;
  const Var out = cell(t.constant(Shape{1, 2}, x), t.constant(Shape{1, 3}, h));
  const auto& wi = cell.weight_ih.value;
  const auto& wh = cell.weight_hh.value;
  const auto& bi = cell.bias_ih.value;
  const auto& bh = cell.bias_hh.value;
  const auto gate_in = [&](int row) { return double(bi[row]) + wi[row * 2] * x[0] + wi[row * 2 + 1] * x[1]; };
  const auto gate_h = [&](int row) {
    double s = bh[row];
    for (int k = 0; k < 3; ++k) s += double(wh[row * 3 + k]) * h[k];
    return s;
  };
  const auto sig = [](double v) { return 1.0 / (1.0 + std::exp(-v)); };
  for (int j = 0; j < 3; ++j) {
    const double r = sig(gate_in(j) + gate_h(j));
    const double z = sig(gate_in(3 + j) + gate_h(3 + j));
    const double n = std::tanh(gate_in(6 + j) + r * gate_h(6 + j));
    CHECK(out.data()[j] == doctest::Approx((1 - z) * n + z * h[j]).epsilon(1e-5));
  }
}

TEST_CASE("GRU cell gradients, single step and unrolled") {
  Rng rng(2);
  const GRUCell cell(3, 4, rng);
  auto x = random_param(Shape{2, 3}, rng, -1, 1, "x");
  auto h = random_param(Shape{2, 4}, rng, -1, 1, "h");
  std::vector<Parameter*> all = cell.parameters();
  all.push_back(x.get());
  all.push_back(h.get());
  check_gradients(all, [&](Tape& t) { return cell(t.param(*x), t.param(*h)); });
  auto xs = random_param(Shape{3, 2, 3}, rng, -1, 1, "xs");
  all.push_back(xs.get());
  check_gradients(all, [&](Tape& t) {
    Var state = t.param(*h);
    for (int step = 0; step < 3; ++step) state = cell(select(t.param(*xs), 0, step) + t.param(*x), state);
    return state;
  });
}

TEST_CASE("Gaussian sampling is reparameterised and seeded") {
  Tape t;
  const Var mu = t.constant(Shape{1000}, std::vector<float>(1000, 2.0f));
  const Var sigma = t.constant(Shape{1000}, std::vector<float>(1000, 0.5f));
  Rng a(42), b(42);
  const Var s1 = normal_rsample(mu, sigma, a), s2 = normal_rsample(mu, sigma, b);
  double m = 0, v = 0;
  for (int i = 0; i < 1000; ++i) {
    CHECK(s1.data()[i] == s2.data()[i]);
    m += s1.data()[i] / 1000.0;
  }
  for (int i = 0; i < 1000; ++i) v += (s1.data()[i] - m) * (s1.data()[i] - m) / 999.0;
  CHECK(m == doctest::Approx(2.0).epsilon(0.05));
  CHECK(std::sqrt(v) == doctest::Approx(0.5).epsilon(0.1));

  Rng rng(3);
  auto pm = random_param(Shape{2, 3}, rng, -1, 1, "mu");
  auto ps = random_param(Shape{2, 3}, rng, 0.5, 1.5, "sigma");
  check_gradients({pm.get(), ps.get()}, [&](Tape& t) {
    Rng noise(9);  // the same noise in every evaluation
    return normal_rsample(t.param(*pm), t.param(*ps), noise);
  });
}

TEST_CASE("Gaussian log-prob and KL: values and gradients") {
  Tape t;
  const Var x = t.constant(Shape{1, 2}, std::vector<float>{0.5f, -1.0f});
  const Var mu = t.constant(Shape{1, 2}, std::vector<float>{0.0f, 1.0f});
  const Var sd = t.constant(Shape{1, 2}, std::vector<float>{1.0f, 2.0f});
  const double c = 0.5 * std::log(2 * std::numbers::pi);
  CHECK(normal_log_prob_sum(x, mu, sd).item() ==
        doctest::Approx((-0.125 - c) + (-0.5 - std::log(2.0) - c)).epsilon(1e-6));
  const Var mu2 = t.constant(Shape{1, 2}, std::vector<float>{1.0f, 0.0f});
  const Var sd2 = t.constant(Shape{1, 2}, std::vector<float>{0.5f, 1.0f});
  // KL(N(mu, sd) || N(mu2, sd2)) = log(s2/s1) + (s1^2 + (m1-m2)^2) / (2 s2^2) - 1/2 per dimension
  const double kl0 = std::log(0.5) + (1.0 + 1.0) / (2 * 0.25) - 0.5;
  const double kl1 = std::log(0.5) + (4.0 + 1.0) / 2.0 - 0.5;
  CHECK(normal_kl_sum(mu, sd, mu2, sd2).item() == doctest::Approx(kl0 + kl1).epsilon(1e-6));
  CHECK(normal_kl_sum(mu, sd, mu, sd).item() == doctest::Approx(0.0));

  Rng rng(4);
  auto px = random_param(Shape{3, 4}, rng, -1, 1, "x");
  auto pm = random_param(Shape{3, 4}, rng, -1, 1, "mu");
  auto ps = random_param(Shape{3, 4}, rng, 0.5, 1.5, "sigma");
  auto pm2 = random_param(Shape{3, 4}, rng, -1, 1, "mu2");
  auto ps2 = random_param(Shape{3, 4}, rng, 0.5, 1.5, "sigma2");
  check_gradients({px.get(), pm.get(), ps.get()},
                  [&](Tape& t) { return normal_log_prob_sum(t.param(*px), t.param(*pm), t.param(*ps)); });
  check_gradients({pm.get(), ps.get(), pm2.get(), ps2.get()}, [&](Tape& t) {
    return normal_kl_sum(t.param(*pm), t.param(*ps), t.param(*pm2), t.param(*ps2));
  });
  // KL with free nats: max(kl, 3) passes the gradient only where kl exceeds 3.
  check_gradients({pm.get(), ps.get(), pm2.get(), ps2.get()}, [&](Tape& t) {
    return maximum(normal_kl_sum(t.param(*pm), t.param(*ps), t.param(*pm2), t.param(*ps2)), t.full(Shape{}, 0.4f));
  });
}

TEST_CASE("tanh-Normal log-prob: stable log-det, values and gradients") {
  Tape t;
  const Var u = t.constant(Shape{1, 3}, std::vector<float>{0.3f, -1.2f, 12.0f});
  const float* ld = tanh_log_det_jacobian(u).data();
  CHECK(ld[0] == doctest::Approx(std::log(1.0 - std::pow(std::tanh(0.3), 2))).epsilon(1e-5));
  CHECK(ld[1] == doctest::Approx(std::log(1.0 - std::pow(std::tanh(-1.2), 2))).epsilon(1e-5));
  // At u = 12 the naive log(1 - tanh^2) is log(0) in float; the stable form stays finite (~ -22.6).
  CHECK(ld[2] == doctest::Approx(2.0 * (std::log(2.0) - 12.0 - std::log1p(std::exp(-24.0)))).epsilon(1e-5));

  const Var mu = t.constant(Shape{1, 3}, std::vector<float>{0.0f, -1.0f, 10.0f});
  const Var sd = t.constant(Shape{1, 3}, std::vector<float>{1.0f, 0.5f, 2.0f});
  const float lp = tanh_normal_log_prob_sum(u, mu, sd).item();
  double expected = 0.0;
  const double uu[3] = {0.3, -1.2, 12.0}, mm[3] = {0.0, -1.0, 10.0}, ss[3] = {1.0, 0.5, 2.0};
  for (int i = 0; i < 3; ++i)
    expected += -0.5 * std::pow((uu[i] - mm[i]) / ss[i], 2) - std::log(ss[i]) - 0.5 * std::log(2 * std::numbers::pi) -
                2.0 * (std::log(2.0) - uu[i] - std::log1p(std::exp(-2.0 * uu[i])));
  CHECK(lp == doctest::Approx(expected).epsilon(1e-5));
  // Through the action: atanh(tanh(u)) recovers u for moderate u.
  const Var a = tanh(slice(u, 1, 0, 2));
  CHECK(tanh_normal_log_prob_of_action_sum(a, slice(mu, 1, 0, 2), slice(sd, 1, 0, 2)).item() ==
        doctest::Approx(tanh_normal_log_prob_sum(slice(u, 1, 0, 2), slice(mu, 1, 0, 2), slice(sd, 1, 0, 2)).item())
            .epsilon(1e-4));
  const Var edge = t.constant(Shape{1, 1}, std::vector<float>{1.0f});
  CHECK(std::isfinite(tanh_normal_log_prob_of_action_sum(edge, t.full(Shape{1, 1}, 0.0f), t.full(Shape{1, 1}, 1.0f)).item()));

  Rng rng(5);
  auto pu = random_param(Shape{2, 3}, rng, -3, 3, "u");
  auto pm = random_param(Shape{2, 3}, rng, -1, 1, "mu");
  auto ps = random_param(Shape{2, 3}, rng, 0.5, 1.5, "sigma");
  check_gradients({pu.get(), pm.get(), ps.get()},
                  [&](Tape& t) { return tanh_normal_log_prob_sum(t.param(*pu), t.param(*pm), t.param(*ps)); });
  // The actor's path: u = mu + sigma * eps, a = tanh(u), log-prob of a.
  check_gradients({pm.get(), ps.get()}, [&](Tape& t) {
    Rng noise(11);
    const Var uu = normal_rsample(t.param(*pm), t.param(*ps), noise);
    return concat({tanh(uu), reshape(tanh_normal_log_prob_sum(uu, t.param(*pm), t.param(*ps)), Shape{2, 1})}, 1);
  });
}
