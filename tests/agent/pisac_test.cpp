// PI-SAC's pieces (baselines.md §5): filter response normalisation with its TLU, BatchNorm in training
// mode and the contrastive CEB loss, each on hand-checked values and against finite differences.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "agent/pisac.h"
#include "core/error.h"
#include "nn/gradcheck.h"

using dn::nn::Var;

TEST_CASE("FRN + TLU: x / sqrt(mean over H, W of x^2 + eps), then max(gamma x + beta, tau); finite differences") {
  dn::agent::FilterResponseNorm frn(1);
  dn::nn::Tape tape;
  // One channel of 2 x 2: nu^2 = (9 + 16 + 0 + 0) / 4 = 6.25, so x / 2.5; tau 0 cuts the negative one.
  const Var x = tape.constant(dn::nn::Shape{1, 1, 2, 2}, std::vector<float>{3, -4, 0, 0});
  const Var y = frn(x);
  CHECK(y.data()[0] == doctest::Approx(3 / std::sqrt(6.25 + 1e-6)));
  CHECK(y.data()[1] == 0.0f);
  CHECK(y.data()[2] == 0.0f);
  dn::Rng rng(3);
  auto in = dn::nn::test::random_param(dn::nn::Shape{2, 3, 3, 3}, rng, 0.2, 2.0, "x");  // positive: away from the TLU's kink
  dn::agent::FilterResponseNorm frn3(3);
  dn::nn::test::check_gradients({in.get()}, [&](dn::nn::Tape& t) { return frn3(t.param(*in)); });
}

TEST_CASE("BatchNorm in training mode: each column standardised by the batch's statistics; finite differences") {
  dn::nn::BatchNormTrain bn(2);
  dn::nn::Tape tape;
  const Var x = tape.constant(dn::nn::Shape{4, 2}, std::vector<float>{1, 10, 2, 20, 3, 30, 4, 40});
  const Var y = bn(x);
  for (int c = 0; c < 2; ++c) {
    double mean = 0, var = 0;
    for (int n = 0; n < 4; ++n) mean += y.data()[n * 2 + c] / 4.0;
    for (int n = 0; n < 4; ++n) var += std::pow(y.data()[n * 2 + c] - mean, 2) / 4.0;
    CHECK(mean == doctest::Approx(0.0).scale(1.0));
    CHECK(var == doctest::Approx(c == 0 ? 1.25 / (1.25 + 1e-3) : 125.0 / (125.0 + 1e-3)).epsilon(1e-4));
  }
  dn::Rng rng(4);
  auto in = dn::nn::test::random_param(dn::nn::Shape{5, 3}, rng, -2, 2, "x");
  dn::nn::BatchNormTrain bn3(3);
  dn::nn::test::check_gradients({in.get()}, [&](dn::nn::Tape& t) { return bn3(t.param(*in)); });
}

TEST_CASE("CEB loss: hand-checked values and finite differences") {
  dn::nn::Tape tape;
  // B = 2, D = 1: z = (0, 1), loc_e = (0, 1) (so log e = 0), loc_b = (0, 3), loc_b1 = loc_b.
  const Var z = tape.constant(dn::nn::Shape{2, 1}, std::vector<float>{0, 1});
  const Var loc_b = tape.constant(dn::nn::Shape{2, 1}, std::vector<float>{0, 3});
  // I_c = 0.5 (z - loc_b)^2 = (0, 2); logits_ij = -0.5 (z_i - b_j)^2 = [[0, -4.5], [-0.5, -2]];
  // I_yz_i = logits_ii - logsumexp_j logits_ij + log 2.
  const double lse0 = std::log(1 + std::exp(-4.5)), lse1 = std::log(std::exp(-0.5) + std::exp(-2.0));
  const double iyz0 = 0 - lse0 + std::log(2.0), iyz1 = -2 - lse1 + std::log(2.0);
  const double beta = 0.01, smoothing = 0.6;
  const double expected = 0.5 * ((beta * 0 - iyz0 + smoothing * beta * 0) + (beta * 2 - iyz1 + smoothing * beta * 2));
  CHECK(dn::agent::ceb_loss(z, z, loc_b, loc_b, beta, smoothing).item() == doctest::Approx(expected).epsilon(1e-6));

  dn::Rng rng(9);
  auto zs = dn::nn::test::random_param(dn::nn::Shape{4, 3}, rng, -1, 1, "z");
  auto e = dn::nn::test::random_param(dn::nn::Shape{4, 3}, rng, -1, 1, "loc_e");
  auto b = dn::nn::test::random_param(dn::nn::Shape{4, 3}, rng, -1, 1, "loc_b");
  auto b1 = dn::nn::test::random_param(dn::nn::Shape{4, 3}, rng, -1, 1, "loc_b1");
  dn::nn::test::check_gradients({zs.get(), e.get(), b.get(), b1.get()}, [&](dn::nn::Tape& t) {
    return dn::agent::ceb_loss(t.param(*zs), t.param(*e), t.param(*b), t.param(*b1), 0.3, 0.6);
  });
}

TEST_CASE("PI-SAC update: CEB-only first, then SAC; the backward encoder trails the online one") {
  dn::agent::PisacConfig c;
  c.image_size = 24;
  c.feature_dim = 6;
  c.conv_filters = 4;
  c.conv_layers = 2;
  c.hidden = 16;
  c.head_hidden = 8;
  c.initial_feature_steps = 1;
  dn::Rng init(2);
  dn::agent::Pisac pisac(2, c, init);
  const int64_t B = 4, A = 2;
  std::vector<uint8_t> pixels(static_cast<size_t>(5 * B * 9 * 24 * 24));
  std::vector<float> actions(static_cast<size_t>(5 * B * A)), rewards(static_cast<size_t>(5 * B));
  dn::Rng rng(5);
  for (auto& p : pixels) p = static_cast<uint8_t>(rng.below(256));
  for (auto& a : actions) a = static_cast<float>(rng.uniform(-1, 1));
  for (auto& r : rewards) r = static_cast<float>(rng.uniform(0, 1));
  const dn::agent::PolicyBatch batch{5, B, nullptr, actions.data(), rewards.data(), pixels.data()};
  auto group = [&](const char* name) {
    for (const auto& [n, params] : pisac.parameter_groups())
      if (n == name) return std::vector<float>(params[0]->value.data(), params[0]->value.data() + params[0]->value.numel());
    FAIL("no group " << name);
    return std::vector<float>{};
  };
  const auto actor0 = group("actor"), backward0 = group("encoder_backward");
  dn::nn::Tape tape;
  dn::Rng noise(6);
  auto m = pisac.update(tape, batch, noise);  // update 0: CEB only
  CHECK(group("actor") == actor0);
  CHECK(group("encoder_backward") != backward0);  // the EMA after the CEB step
  for (const auto& [name, v] : m)
    if (name == "policy/q_loss") CHECK(v == 0.0);
  m = pisac.update(tape, batch, noise);  // update 1: SAC, then CEB
  CHECK(group("actor") != actor0);
  for (const auto& [name, v] : m) CHECK_MESSAGE(std::isfinite(v), name);
  CHECK(pisac.updates() == 2);
  dn::agent::PolicyBatch short_window = batch;
  short_window.time = 2;
  CHECK_THROWS_AS(pisac.update(tape, short_window, noise), dn::Error);
}
