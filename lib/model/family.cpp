#include "model/family.h"

#include "core/error.h"
#include "model/rssm_family.h"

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

// The one factory of world-model families: a new family is a new entry here.
std::unique_ptr<WorldModelFamily> make_world_model(const FamilyConfig& config, Rng& init) {
  if (config.kind == "denoised" || config.kind == "dreamer") return std::make_unique<RssmFamily>(config, init);
  fail(DN_EINVAL, "unknown model.kind '" + config.kind + "' (denoised, dreamer)");
}

}  // namespace dn::model
