#include "analysis/region_error.h"

#include <algorithm>
#include <string>
#include <tuple>
#include <vector>

#include "analysis/encode.h"
#include "core/error.h"

namespace dn::analysis {

namespace {

// The features of step 0 repeated `steps` times (the constant part of a signal or noise decode).
std::vector<float> repeat_first(const std::vector<float>& features, int64_t dim, int64_t steps) {
  std::vector<float> out(static_cast<size_t>(dim * steps));
  for (int64_t t = 0; t < steps; ++t) std::copy_n(features.begin(), dim, out.begin() + t * dim);
  return out;
}

}  // namespace

std::vector<uint8_t> foreground_mask(const uint8_t* frames, const uint8_t* clean, int64_t pixels) {
  std::vector<uint8_t> mask(static_cast<size_t>(pixels));
  for (int64_t p = 0; p < pixels; ++p) {
    const uint8_t *o = frames + 3 * p, *c = clean + 3 * p;
    mask[static_cast<size_t>(p)] = o[0] == c[0] && o[1] == c[1] && o[2] == c[2];
  }
  return mask;
}

SequenceDecodes decode_sequence(const model::WorldModel& model, const uint8_t* frames, const float* actions,
                                int64_t steps, uint64_t seed) {
  const int64_t S = model.config().image_size;
  const Encoding e = encode_sequence(model, frames, actions, steps, seed, /*posterior_mean=*/false);
  const float* y = e.y.empty() ? nullptr : e.y.data();
  const float* z = e.z.empty() ? nullptr : e.z.data();
  SequenceDecodes d;
  d.full.resize(static_cast<size_t>(steps * S * S * 3));
  decode_features(model, e.x.data(), y, z, steps, d.full.data());
  if (y || z) {
    d.signal.resize(d.full.size());
    d.noise.resize(d.full.size());
    const std::vector<float> y0 = y ? repeat_first(e.y, e.y_dim, steps) : std::vector<float>{};
    const std::vector<float> z0 = z ? repeat_first(e.z, e.z_dim, steps) : std::vector<float>{};
    decode_features(model, e.x.data(), y ? y0.data() : nullptr, z ? z0.data() : nullptr, steps, d.signal.data());
    const std::vector<float> x0 = repeat_first(e.x, e.x_dim, steps);
    decode_features(model, x0.data(), y, z, steps, d.noise.data());
  }
  return d;
}

std::pair<double, double> region_mse(const uint8_t* images, const uint8_t* frames, const uint8_t* foreground, int64_t pixels) {
  int64_t fg = 0;
  for (int64_t p = 0; p < pixels; ++p) fg += foreground[p] != 0;
  if (fg == 0 || fg == pixels)
    fail(DN_EINVAL, "region error: the frames have no " + std::string(fg == 0 ? "foreground" : "background") +
                        " pixels (is this an env with a video background?)");
  double sum[2] = {0, 0};  // foreground, background
  for (int64_t p = 0; p < pixels; ++p)
    for (int ch = 0; ch < 3; ++ch) {
      const double d = (static_cast<double>(images[3 * p + ch]) - frames[3 * p + ch]) / 255.0;
      sum[foreground[p] != 0 ? 0 : 1] += d * d;
    }
  return {sum[0] / (3.0 * static_cast<double>(fg)), sum[1] / (3.0 * static_cast<double>(pixels - fg))};
}

RegionErrors region_errors(const model::WorldModel& model, const uint8_t* frames, const uint8_t* foreground,
                           const float* actions, int64_t steps, uint64_t seed) {
  const int64_t S = model.config().image_size, pixels = steps * S * S;
  const SequenceDecodes decodes = decode_sequence(model, frames, actions, steps, seed);
  RegionErrors r;
  std::tie(r.foreground, r.background) = region_mse(decodes.full.data(), frames, foreground, pixels);
  int64_t fg = 0;
  for (int64_t p = 0; p < pixels; ++p) fg += foreground[p] != 0;
  r.foreground_fraction = static_cast<double>(fg) / static_cast<double>(pixels);
  if (!decodes.signal.empty()) {
    r.signal_foreground = region_mse(decodes.signal.data(), frames, foreground, pixels).first;
    r.noise_background = region_mse(decodes.noise.data(), frames, foreground, pixels).second;
  }
  return r;
}

}  // namespace dn::analysis
