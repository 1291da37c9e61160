#include "analysis/region_error.h"

#include <algorithm>
#include <string>
#include <tuple>
#include <vector>

#include "analysis/encode.h"
#include "core/error.h"

namespace dn::analysis {

std::vector<uint8_t> foreground_mask(const uint8_t* frames, const uint8_t* clean, int64_t pixels) {
  std::vector<uint8_t> mask(static_cast<size_t>(pixels));
  for (int64_t p = 0; p < pixels; ++p) {
    const uint8_t *o = frames + 3 * p, *c = clean + 3 * p;
    mask[static_cast<size_t>(p)] = o[0] == c[0] && o[1] == c[1] && o[2] == c[2];
  }
  return mask;
}

SequenceDecodes decode_sequence(const model::WorldModelFamily& model, const uint8_t* frames, const float* actions,
                                int64_t steps, uint64_t seed) {
  const int64_t S = model.image_size();
  const Encoding e = encode_sequence(model, frames, actions, steps, seed, /*posterior_mean=*/false);
  SequenceDecodes d;
  d.full.resize(static_cast<size_t>(steps * S * S * 3));
  decode_features(model, e.features.data(), steps, d.full.data());
  // The family's "signal" and "noise" views (Denoised MDP: the noise held at step 0 / the signal held).
  const auto views = model.decode_views();
  for (size_t v = 0; v < views.size(); ++v) {
    std::vector<uint8_t>* out = views[v].name == "signal" ? &d.signal : views[v].name == "noise" ? &d.noise : nullptr;
    if (!out) continue;
    out->resize(d.full.size());
    model.decode_view(v, e.features.data(), steps, out->data());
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

RegionErrors region_errors(const model::WorldModelFamily& model, const uint8_t* frames, const uint8_t* foreground,
                           const float* actions, int64_t steps, uint64_t seed) {
  const int64_t S = model.image_size(), pixels = steps * S * S;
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
