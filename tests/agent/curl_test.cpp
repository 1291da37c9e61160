// CURL's pieces (baselines.md §4): the bilinear InfoNCE on hand-checked values and against finite
// differences, crops by pixel, the encoder's delta-orthogonal init, the momentum (key) encoder, the
// official double contrastive step, and one whole update's bookkeeping.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "agent/curl.h"
#include "core/error.h"
#include "nn/gradcheck.h"

using dn::agent::Curl;
using dn::agent::CurlConfig;
using dn::nn::Var;

namespace {

CurlConfig small_config() {
  CurlConfig c;
  c.image_size = 24;
  c.crop_size = 20;
  c.feature_dim = 6;
  c.conv_filters = 4;
  c.conv_layers = 2;
  c.hidden = 16;
  return c;
}

// A batch of B stacked transitions with a pattern in every pixel.
struct Transitions {
  std::vector<uint8_t> pixels;
  std::vector<float> actions, rewards;
};

Transitions transitions(const CurlConfig& c, int64_t B, int64_t A, uint64_t seed) {
  dn::Rng rng(seed);
  Transitions t;
  t.pixels.resize(static_cast<size_t>(2 * B * 3 * c.frames * c.image_size * c.image_size));
  for (auto& p : t.pixels) p = static_cast<uint8_t>(rng.below(256));
  t.actions.resize(static_cast<size_t>(2 * B * A));
  for (auto& a : t.actions) a = static_cast<float>(rng.uniform(-1, 1));
  t.rewards.resize(static_cast<size_t>(2 * B));
  for (auto& r : t.rewards) r = static_cast<float>(rng.uniform(0, 1));
  return t;
}

std::vector<float> values_of(const std::vector<dn::nn::Parameter*>& params) {
  std::vector<float> out;
  for (const auto* p : params) out.insert(out.end(), p->value.data(), p->value.data() + p->value.numel());
  return out;
}

std::vector<dn::nn::Parameter*> group(const Curl& curl, const std::string& name) {
  for (const auto& [n, params] : curl.parameter_groups())
    if (n == name) return params;
  FAIL("no group " << name);
  return {};
}

}  // namespace

TEST_CASE("bilinear InfoNCE: hand-checked values and finite differences") {
  dn::nn::Tape tape;
  // logits = [[1, 0], [2, 0]], the positives on the diagonal (1 and 0): row cross-entropies
  // log(e + 1) - 1 = log(1 + e^-1) and log(e^2 + 1) - 0 = 2 + log(1 + e^-2).
  const Var anchors = tape.constant(dn::nn::Shape{2, 1}, std::vector<float>{1, 2});
  const Var w = tape.constant(dn::nn::Shape{1, 1}, std::vector<float>{1});
  const Var keys = tape.constant(dn::nn::Shape{2, 1}, std::vector<float>{1, 0});
  const double expected = 0.5 * (std::log1p(std::exp(-1.0)) + 2.0 + std::log1p(std::exp(-2.0)));
  CHECK(dn::agent::bilinear_info_nce(anchors, w, keys).item() == doctest::Approx(expected).epsilon(1e-6));
  // Large logits stay finite (the row maximum is taken out).
  const Var big = tape.constant(dn::nn::Shape{2, 1}, std::vector<float>{300, -300});
  CHECK(std::isfinite(dn::agent::bilinear_info_nce(big, w, keys).item()));

  dn::Rng rng(5);
  auto a = dn::nn::test::random_param(dn::nn::Shape{5, 3}, rng, -1, 1, "anchors");
  auto m = dn::nn::test::random_param(dn::nn::Shape{3, 3}, rng, -1, 1, "w");
  auto k = dn::nn::test::random_param(dn::nn::Shape{5, 3}, rng, -1, 1, "keys");
  dn::nn::test::check_gradients({a.get(), m.get(), k.get()}, [&](dn::nn::Tape& t) {
    return dn::agent::bilinear_info_nce(t.param(*a), t.param(*m), t.param(*k));
  });
}

TEST_CASE("crops: sample n's window at (dy[n], dx[n]) of every channel, by pixel; offsets outside refused") {
  const int64_t N = 2, C = 3, S = 5, K = 3;
  std::vector<uint8_t> stacks(static_cast<size_t>(N * C * S * S));
  for (size_t i = 0; i < stacks.size(); ++i) stacks[i] = static_cast<uint8_t>(i % 251);
  const int dy[2] = {0, 2}, dx[2] = {1, 2};
  std::vector<float> out(static_cast<size_t>(N * C * K * K));
  dn::agent::crop_stacks(stacks.data(), N, C, S, K, dy, dx, out.data());
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t y = 0; y < K; ++y)
        for (int64_t x = 0; x < K; ++x)
          CHECK(out[((n * C + c) * K + y) * K + x] == stacks[((n * C + c) * S + y + dy[n]) * S + x + dx[n]]);
  const int bad[2] = {0, 3};
  CHECK_THROWS_AS(dn::agent::crop_stacks(stacks.data(), N, C, S, K, dy, bad, out.data()), dn::Error);
}

TEST_CASE("CURL encoder: delta-orthogonal convs, targets start as copies, W uniform in [0, 1)") {
  dn::Rng init(3);
  Curl curl(2, small_config(), init);
  const auto conv = group(curl, "encoder");
  const auto& w0 = conv[0]->value;  // [4, 9, 3, 3]
  const int64_t out = w0.shape()[0], in = w0.shape()[1];
  for (int64_t o = 0; o < out; ++o)
    for (int64_t i = 0; i < in; ++i)
      for (int64_t t = 0; t < 9; ++t)
        if (t != 4) CHECK(w0[(o * in + i) * 9 + t] == 0.0f);
  // Centre taps: orthonormal rows (out <= in) times sqrt 2.
  for (int64_t a = 0; a < out; ++a)
    for (int64_t b = 0; b < out; ++b) {
      double dot = 0;
      for (int64_t i = 0; i < in; ++i) dot += static_cast<double>(w0[(a * in + i) * 9 + 4]) * w0[(b * in + i) * 9 + 4];
      CHECK(dot == doctest::Approx(a == b ? 2.0 : 0.0).epsilon(1e-5).scale(1.0));
    }
  CHECK(values_of(conv) == values_of(group(curl, "encoder_target")));
  CHECK(values_of(group(curl, "q1")) == values_of(group(curl, "q1_target")));
  for (float v : values_of(group(curl, "bilinear"))) CHECK((v >= 0.0f && v < 1.0f));
}

TEST_CASE("CURL update: the key encoder moves by tau_encoder toward the online one; the double contrastive step") {
  const int64_t B = 6, A = 2;
  CurlConfig c = small_config();
  const Transitions t = transitions(c, B, A, 11);
  const dn::agent::PolicyBatch batch{2, B, nullptr, t.actions.data(), t.rewards.data(), t.pixels.data()};

  SUBCASE("momentum: target' = fma(tau, online after the critic step, (1 - tau) target)") {
    c.encoder_lr = 0;  // the contrastive step leaves the online encoder where the critic step put it
    dn::Rng init(1), noise(2);
    Curl curl(A, c, init);
    const std::vector<float> before = values_of(group(curl, "encoder_target"));
    dn::nn::Tape tape;
    const auto m = curl.update(tape, batch, noise);
    const std::vector<float> online = values_of(group(curl, "encoder")), after = values_of(group(curl, "encoder_target"));
    REQUIRE(online.size() == after.size());
    int moved = 0;
    for (size_t i = 0; i < after.size(); ++i) {
      CHECK(after[i] == std::fma(0.05f, online[i], 0.95f * before[i]));
      moved += online[i] != before[i];
    }
    CHECK(moved > 0);  // the critic's loss reached the encoder
    CHECK(curl.updates() == 1);
    for (const auto& [name, v] : m) CHECK_MESSAGE(std::isfinite(v), name);
  }

  SUBCASE("the official double step moves the encoder twice as far on the contrastive loss alone") {
    c.critic_lr = 0;  // only the contrastive steps move the encoder (Adam's first step: lr x sign(g))
    std::vector<float> start, moved_once, moved_twice;
    for (const bool twice : {false, true}) {
      c.double_contrastive_step = twice;
      dn::Rng init(1), noise(2);
      Curl curl(A, c, init);
      start = values_of(group(curl, "encoder"));
      dn::nn::Tape tape;
      curl.update(tape, batch, noise);
      (twice ? moved_twice : moved_once) = values_of(group(curl, "encoder"));
    }
    int compared = 0;
    for (size_t i = 0; i < start.size(); ++i) {
      const double once = moved_once[i] - start[i], both = moved_twice[i] - start[i];
      if (std::fabs(once) < 1e-5) continue;
      CHECK(both == doctest::Approx(2 * once).epsilon(1e-3));
      ++compared;
    }
    CHECK(compared > 10);
  }
}

TEST_CASE("CURL acts on the centre crop of uncropped stacks") {
  const CurlConfig c = small_config();
  dn::Rng init(4);
  Curl curl(2, c, init);
  dn::nn::Tape tape;
  std::vector<float> obs(static_cast<size_t>(curl.observation_size()));
  dn::Rng rng(9);
  for (float& v : obs) v = static_cast<float>(rng.below(256));
  const auto d = curl.action_distribution(tape.constant(dn::nn::Shape{1, curl.observation_size()}, obs));
  CHECK(d.mean.shape()[1] == 2);
  // Pixels outside the centre crop do not matter.
  std::vector<float> edited = obs;
  edited[0] = 255 - edited[0];  // the corner of channel 0
  const auto e = curl.action_distribution(tape.constant(dn::nn::Shape{1, curl.observation_size()}, edited));
  CHECK(e.mean.data()[0] == d.mean.data()[0]);
  CHECK_THROWS_AS(curl.action_distribution(tape.constant(dn::nn::Shape{1, 7}, std::vector<float>(7))), dn::Error);
}
