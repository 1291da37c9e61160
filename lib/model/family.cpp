#include "model/family.h"

#include <algorithm>
#include <span>
#include <string>

#include "core/error.h"
#include "model/rssm_family.h"
#include "model/tia_family.h"

namespace dn::model {

int64_t WorldModelFamily::feature_size() const {
  int64_t n = 0;
  for (const auto& g : feature_groups()) n += g.size;
  return n;
}

std::vector<std::pair<std::string, const nn::Adam*>> WorldModelFamily::optimizers() const {
  std::vector<std::pair<std::string, const nn::Adam*>> out;
  for (const auto& [name, adam] : const_cast<WorldModelFamily*>(this)->optimizers()) out.emplace_back(name, adam);
  return out;
}

std::vector<DecodeView> WorldModelFamily::decode_views() const {
  const auto& groups = feature_groups();
  if (groups.size() < 2) return {};
  std::string signal = "signal " + groups[0].name + "_t", noise = "noise " + groups[0].name + "_0";
  for (size_t g = 1; g < groups.size(); ++g) {
    signal += ", " + groups[g].name + "_0";
    noise += ", " + groups[g].name + "_t";
  }
  return {{"signal", signal}, {"noise", noise}};
}

void WorldModelFamily::decode_view(size_t view, const float* features, int64_t steps, uint8_t* images) const {
  if (view >= decode_views().size()) fail(DN_EINVAL, "decode view " + std::to_string(view) + " does not exist");
  if (!features || steps < 1) fail(DN_EINVAL, "decode view: no features");
  // Hold the signal group (noise view) or the noise groups (signal view) at their step-0 values.
  const int64_t width = feature_size(), signal = signal_size();
  std::vector<float> held(features, features + steps * width);
  const int64_t begin = view == 0 ? signal : 0, end = view == 0 ? width : signal;
  for (int64_t t = 1; t < steps; ++t) std::copy(features + begin, features + end, held.begin() + t * width + begin);
  decode(held.data(), steps, images);
}

void WorldModelFamily::decode_in_chunks(const float* features, int64_t count, uint8_t* images,
                                        const std::function<std::pair<nn::Var, float>(nn::Var rows)>& image_of) const {
  if (!features) fail(DN_EINVAL, "decode: features are NULL");
  constexpr int64_t kChunk = 50;  // feature rows decoded per tape
  const int64_t S = image_size(), F = feature_size();
  nn::Tape tape;
  for (int64_t r0 = 0; r0 < count; r0 += kChunk) {
    const int64_t n = std::min(kChunk, count - r0);
    tape.clear();
    const nn::Var rows = tape.constant(nn::Shape{n, F}, std::span<const float>(features + r0 * F, static_cast<size_t>(n * F)));
    const auto [image, offset] = image_of(rows);
    model_output_to_frames(image.data(), n, image.shape()[1], static_cast<int>(S), offset, images + r0 * S * S * 3);
  }
}

// The one factory of world-model families: a new family is a new entry here.
std::unique_ptr<WorldModelFamily> make_world_model(const FamilyConfig& config, Rng& init) {
  if (config.kind == "denoised" || config.kind == "dreamer") return std::make_unique<RssmFamily>(config, init);
  if (config.kind == "tia") return std::make_unique<TiaFamily>(config, init);
  fail(DN_EINVAL, "unknown model.kind '" + config.kind + "' (denoised, dreamer, tia)");
}

}  // namespace dn::model
