#include "model/family.h"

#include <algorithm>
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

// The one factory of world-model families: a new family is a new entry here.
std::unique_ptr<WorldModelFamily> make_world_model(const FamilyConfig& config, Rng& init) {
  if (config.kind == "denoised" || config.kind == "dreamer") return std::make_unique<RssmFamily>(config, init);
  if (config.kind == "tia") return std::make_unique<TiaFamily>(config, init);
  fail(DN_EINVAL, "unknown model.kind '" + config.kind + "' (denoised, dreamer, tia)");
}

}  // namespace dn::model
