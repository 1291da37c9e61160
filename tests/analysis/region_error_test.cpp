#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "analysis/region_error.h"
#include "core/rng.h"
#include "model/world_model.h"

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
void make_decoder_constant(model::WorldModel& m, const float rgb[3]) {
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
    model::WorldModel m(tiny_config(with_y), init);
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
