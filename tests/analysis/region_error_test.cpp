#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "analysis/region_error.h"
#include "core/rng.h"
#include "model/rssm_family.h"
#include "model/world_model.h"
#include "nn/adam.h"
#include "nn/modules.h"
#include "nn/tape.h"

using namespace dn;

namespace {

model::WorldModelConfig tiny_config(bool with_y) {
  model::WorldModelConfig c;
  c.sizes = {16, 4, with_y ? 16 : 0, with_y ? 4 : 0, 0, 0, true};
  c.action_dim = 2;
  c.embedding_size = 32;
  c.cnn_depth = 4;
  c.decoder_hidden = 32;
  c.reward_hidden = 32;
  return c;
}

// A decoder whose output is the constant `rgb` (in [-0.5, 0.5]) at every pixel: the last transposed
// conv's weights zeroed, its bias set.
void make_decoder_constant(const model::WorldModelFamily& m, const float rgb[3]) {
  for (nn::Parameter* p : m.parameters()) {
    if (p->name == "decoder.deconv3.weight") p->value.fill(0.0f);
    if (p->name == "decoder.deconv3.bias")
      for (int c = 0; c < 3; ++c) p->value.data()[c] = rgb[c];
  }
}

}  // namespace

TEST_CASE("foreground mask: pixels equal to the noiseless twin on all three channels") {
  const std::vector<uint8_t> frames = {10, 20, 30, /**/ 10, 20, 30, /**/ 5, 5, 5, /**/ 1, 2, 4};
  const std::vector<uint8_t> clean = {10, 20, 30, /**/ 10, 20, 31, /**/ 0, 0, 255, /**/ 1, 2, 4};
  CHECK(analysis::foreground_mask(frames.data(), clean.data(), 4) == std::vector<uint8_t>{1, 0, 0, 1});
}

TEST_CASE("region errors: a constant decoder's error by region, computed by hand") {
  for (bool with_y : {false, true}) {
    CAPTURE(with_y);
    Rng init(3);
    const model::RssmFamily m(model::FamilyConfig{.kind = with_y ? "denoised" : "dreamer", .network = tiny_config(with_y)}, init);
    const float out[3] = {0.1f, -0.2f, 0.3f};  // decoded pixel (153.0, 76.5, 204.0) / 255 before rounding
    make_decoder_constant(m, out);
    const int64_t steps = 3, S = 64, P = S * S;
    std::vector<uint8_t> frames(static_cast<size_t>(steps * P * 3)), mask(static_cast<size_t>(steps * P));
    std::vector<float> actions(static_cast<size_t>(steps * 2), 0.5f);
    Rng data(4);
    double fg_sum = 0, bg_sum = 0;
    int64_t fg = 0;
    const uint8_t decoded[3] = {153, 77, 204};  // round((v + 0.5) * 255), as decode_features stores it
    for (int64_t p = 0; p < steps * P; ++p) {
      const int64_t x = p % S, y = (p / S) % S;
      mask[static_cast<size_t>(p)] = x >= 20 && x < 30 && y >= 10 && y < 40;  // a 10 x 30 "agent"
      double sq = 0;
      for (int c = 0; c < 3; ++c) {
        const uint8_t v = static_cast<uint8_t>(data.below(256));
        frames[static_cast<size_t>(3 * p + c)] = v;
        const double d = (decoded[c] - v) / 255.0;
        sq += d * d;
      }
      (mask[static_cast<size_t>(p)] ? fg_sum : bg_sum) += sq;
      fg += mask[static_cast<size_t>(p)];
    }
    const analysis::RegionErrors e = analysis::region_errors(m, frames.data(), mask.data(), actions.data(), steps, 9);
    CHECK(fg == steps * 300);
    CHECK(e.foreground_fraction == doctest::Approx(300.0 / P));
    CHECK(e.foreground == doctest::Approx(fg_sum / (3.0 * fg)).epsilon(1e-9));
    CHECK(e.background == doctest::Approx(bg_sum / (3.0 * (steps * P - fg))).epsilon(1e-9));
    CHECK(e.signal_foreground.has_value() == with_y);
    CHECK(e.noise_background.has_value() == with_y);
    if (with_y) {  // the decoder ignores its input, so the signal and noise decodes equal the full one
      CHECK(*e.signal_foreground == doctest::Approx(e.foreground).epsilon(1e-12));
      CHECK(*e.noise_background == doctest::Approx(e.background).epsilon(1e-12));
    }
    std::vector<uint8_t> none(mask.size(), 0);
    CHECK_THROWS(analysis::region_errors(m, frames.data(), none.data(), actions.data(), steps, 9));
  }
}

namespace {

// A tiny video-background episode: a gray wave drifting by itself behind a red 12x12 square that the
// actions move and a green 10x10 square fixed for the episode; `mask` marks the squares.
struct SyntheticEpisode {
  std::vector<uint8_t> frames, mask;  // [T, 64, 64, 3], [T, 64, 64]
  std::vector<float> actions;         // [T, 2], row t = a_{t-1}
  double backdrop_foreground = 0;     // MSE on the squares of drawing the wave there instead
};

SyntheticEpisode synthetic_episode(Rng& rng, int64_t steps) {
  constexpr int S = 64;
  SyntheticEpisode e;
  e.frames.resize(static_cast<size_t>(steps) * S * S * 3);
  e.mask.resize(static_cast<size_t>(steps) * S * S);
  e.actions.assign(static_cast<size_t>(steps) * 2, 0.0f);
  double ax = rng.uniform(4, 48), ay = rng.uniform(4, 48), phase = rng.uniform(0, 6.28);
  const int tx = static_cast<int>(rng.below(50)), ty = static_cast<int>(rng.below(50));
  double sq = 0;
  int64_t n = 0;
  for (int64_t t = 0; t < steps; ++t) {
    if (t > 0) {
      for (int k = 0; k < 2; ++k) e.actions[static_cast<size_t>(2 * t + k)] = static_cast<float>(rng.uniform(-1, 1));
      ax = std::clamp(ax + 6.0 * e.actions[static_cast<size_t>(2 * t)], 0.0, 52.0);
      ay = std::clamp(ay + 6.0 * e.actions[static_cast<size_t>(2 * t + 1)], 0.0, 52.0);
      phase += rng.uniform(0.2, 0.8);  // the video moves whatever the agent does
    }
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const size_t p = static_cast<size_t>((t * S + y) * S + x);
        const auto wave = static_cast<uint8_t>(128 + 90 * std::sin(0.2 * x + 0.15 * y + phase));
        const bool agent = x >= ax && x < ax + 12 && y >= ay && y < ay + 12, target = x >= tx && x < tx + 10 && y >= ty && y < ty + 10;
        const uint8_t rgb[3] = {agent ? uint8_t{230} : target ? uint8_t{60} : wave, agent ? uint8_t{50} : target ? uint8_t{220} : wave,
                                agent ? uint8_t{40} : target ? uint8_t{60} : wave};
        e.mask[p] = agent || target;
        for (int c = 0; c < 3; ++c) {
          e.frames[3 * p + c] = rgb[c];
          if (e.mask[p]) sq += (rgb[c] - wave) * (rgb[c] - wave) / (255.0 * 255.0), ++n;
        }
      }
  }
  e.backdrop_foreground = sq / n;
  return e;
}

}  // namespace

TEST_CASE("a debug-sized world model learns the agent in front of a moving video (a tiny batch)") {
  // The regression of issue 19's path: the pixel loss, posterior and decoder must carry the squares, not
  // only the background. Fitting one fixed batch is fast; a path that cannot (an agent the decoder never
  // sees, a mask or alignment error) leaves the squares at the backdrop's error while the wave is learned.
  constexpr int64_t T = 8, B = 2, S = 64;
  Rng data(21), init(22), noise(23);
  std::vector<SyntheticEpisode> episodes;
  for (int64_t b = 0; b < B; ++b) episodes.push_back(synthetic_episode(data, T));
  model::SequenceBatch batch;
  batch.time = T, batch.batch = B;
  batch.images.resize(static_cast<size_t>(T * B * 3 * S * S));
  batch.actions.resize(static_cast<size_t>(T * B * 2));
  batch.rewards.assign(static_cast<size_t>(T * B), 0.0f);
  for (int64_t t = 0; t < T; ++t)
    for (int64_t b = 0; b < B; ++b) {
      const size_t row = static_cast<size_t>(t * B + b);
      model::frames_to_model_input(episodes[static_cast<size_t>(b)].frames.data() + t * S * S * 3, 1, S,
                                   batch.images.data() + row * 3 * S * S);
      for (int k = 0; k < 2; ++k) batch.actions[2 * row + k] = episodes[static_cast<size_t>(b)].actions[static_cast<size_t>(2 * t + k)];
    }
  model::WorldModelConfig c = tiny_config(true);
  c.kl.beta_y = 0.25;
  model::RssmFamily m(model::FamilyConfig{.kind = "denoised", .network = c, .lr = 6e-4, .adam_eps = 1e-7, .grad_clip = 100.0}, init);
  nn::Tape tape;
  auto errors = [&]() {
    analysis::RegionErrors mean;
    for (const SyntheticEpisode& e : episodes) {
      const analysis::RegionErrors r = analysis::region_errors(m, e.frames.data(), e.mask.data(), e.actions.data(), T, 5);
      mean.foreground += r.foreground / B, mean.background += r.background / B;
    }
    return mean;
  };
  const double backdrop = (episodes[0].backdrop_foreground + episodes[1].backdrop_foreground) / 2;
  auto train = [&](int updates) {
    for (int u = 0; u < updates; ++u) m.step(tape, batch, noise, true);
    return errors();
  };
  // Measured (seeds as above): at 200 updates the wave is learned and drawn over the squares (foreground
  // 0.089, background 0.008); by 500 the squares are drawn too (foreground about 0.04 against the
  // backdrop's 0.172).
  const analysis::RegionErrors early = train(200), late = train(300);
  MESSAGE("foreground " << early.foreground << " -> " << late.foreground << ", background " << early.background << " -> "
                        << late.background << " (backdrop " << backdrop << ")");
  CHECK(late.background < 0.01);
  CHECK(late.foreground < 0.4 * backdrop);
  CHECK(late.foreground < 0.75 * early.foreground);
}
