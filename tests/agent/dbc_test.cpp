// DBC's pieces (baselines.md §3): Huber, the bisimulation loss on hand-checked values and against finite
// differences, the transition model's sigma range, and one update's bookkeeping.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "agent/dbc.h"
#include "core/error.h"
#include "nn/gradcheck.h"

using dn::agent::Dbc;
using dn::agent::DbcConfig;
using dn::nn::Var;

TEST_CASE("Huber: 0.5 x^2 inside [-1, 1], |x| - 0.5 outside; finite differences") {
  dn::nn::Tape tape;
  const Var x = tape.constant(dn::nn::Shape{6}, std::vector<float>{-3, -1, -0.5f, 0, 0.25f, 2});
  const Var y = dn::agent::huber(x);
  const float expected[6] = {2.5f, 0.5f, 0.125f, 0.0f, 0.03125f, 1.5f};
  for (int i = 0; i < 6; ++i) CHECK(y.data()[i] == doctest::Approx(expected[i]));
  dn::Rng rng(2);
  auto p = dn::nn::test::random_param(dn::nn::Shape{20}, rng, -3, 3, "x");
  for (float& v : p->value.span())
    if (std::fabs(std::fabs(v) - 1.0f) < 0.05f) v += 0.1f;  // off the kinks
  dn::nn::test::check_gradients({p.get()}, [&](dn::nn::Tape& t) { return dn::agent::huber(t.param(*p)); });
}

TEST_CASE("bisimulation loss: hand-checked pair, and finite differences in the latents") {
  dn::nn::Tape tape;
  // Two samples swapped with each other, one dimension: h = (0, 0.5), r = (0, 2), mu = (0, 3), sigma = (1, 1).
  // d_z = Huber(-0.5) = 0.125 for both; d_r = Huber(2) = 1.5; d_T = |0 - 3| = 3; target 1.5 + 0.99 * 3.
  const Var h = tape.constant(dn::nn::Shape{2, 1}, std::vector<float>{0, 0.5f});
  const float r[2] = {0, 2}, mu[2] = {0, 3}, sigma[2] = {1, 1};
  const double expected = std::pow(0.125 - (1.5 + 0.99 * 3), 2);
  CHECK(dn::agent::bisimulation_loss(h, r, mu, sigma, {1, 0}, 0.99).item() == doctest::Approx(expected));
  // The identity pairing compares each sample with itself: zero.
  CHECK(dn::agent::bisimulation_loss(h, r, mu, sigma, {0, 1}, 0.99).item() == 0.0);
  CHECK_THROWS_AS(dn::agent::bisimulation_loss(h, r, mu, sigma, {0}, 0.99), dn::Error);

  dn::Rng rng(8);
  auto lat = dn::nn::test::random_param(dn::nn::Shape{5, 3}, rng, -0.4, 0.4, "h");  // differences stay inside Huber's kink
  std::vector<float> rewards(5), mus(15), sigmas(15);
  for (auto& v : rewards) v = static_cast<float>(rng.uniform(0, 1));
  for (auto& v : mus) v = static_cast<float>(rng.uniform(-1, 1));
  for (auto& v : sigmas) v = static_cast<float>(rng.uniform(0.1, 2));
  const std::vector<int> perm{3, 0, 4, 1, 2};
  dn::nn::test::check_gradients({lat.get()}, [&](dn::nn::Tape& t) {
    return dn::agent::bisimulation_loss(t.param(*lat), rewards.data(), mus.data(), sigmas.data(), perm, 0.99);
  });
}

TEST_CASE("DBC transition model: sigma in (1e-4, 10); one update trains the models and the encoder") {
  DbcConfig c;
  c.image_size = c.crop_size = 24;
  c.feature_dim = 6;
  c.conv_filters = 4;
  c.conv_layers = 2;
  c.hidden = 16;
  c.transition_hidden = 16;
  dn::Rng init(1);
  dn::agent::ProbabilisticTransition t(6, 2, 16, init);
  dn::nn::Tape tape;
  std::vector<float> x(8 * 3);
  for (size_t i = 0; i < x.size(); ++i) x[i] = static_cast<float>(i) * 40.0f - 400.0f;  // saturate both ways
  const auto [mu, sigma] = t(tape.constant(dn::nn::Shape{3, 8}, x));
  for (int64_t i = 0; i < sigma.numel(); ++i) CHECK((sigma.data()[i] >= 1e-4f && sigma.data()[i] <= 10.0f));

  const int64_t B = 6, A = 2;
  std::vector<uint8_t> pixels(static_cast<size_t>(2 * B * 9 * 24 * 24));
  std::vector<float> actions(static_cast<size_t>(2 * B * A)), rewards(static_cast<size_t>(2 * B));
  dn::Rng rng(3);
  for (auto& p : pixels) p = static_cast<uint8_t>(rng.below(256));
  for (auto& a : actions) a = static_cast<float>(rng.uniform(-1, 1));
  for (auto& r : rewards) r = static_cast<float>(rng.uniform(0, 1));
  Dbc dbc(A, c, init);
  std::vector<std::vector<float>> before;
  const auto groups = dbc.parameter_groups();
  for (const auto& [name, params] : groups) before.push_back(std::vector<float>(params[0]->value.data(), params[0]->value.data() + params[0]->value.numel()));
  dn::Rng noise(4);
  const auto m = dbc.update(tape, dn::agent::PolicyBatch{2, B, nullptr, actions.data(), rewards.data(), pixels.data()}, noise);
  for (const auto& [name, v] : m) CHECK_MESSAGE(std::isfinite(v), name);
  // Every trained group moved (the transition and reward models, the encoder; the actor at update 0).
  for (size_t g = 0; g < groups.size(); ++g) {
    const auto& [name, params] = groups[g];
    if (name == "log_alpha") continue;
    const std::vector<float> now(params[0]->value.data(), params[0]->value.data() + params[0]->value.numel());
    CHECK_MESSAGE(now != before[g], name);
  }
  CHECK(dbc.updates() == 1);
}
