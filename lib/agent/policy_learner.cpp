#include "agent/policy_learner.h"

#include "agent/actor_critic.h"
#include "agent/curl.h"
#include "agent/dbc.h"
#include "agent/latent_sac.h"
#include "core/error.h"

namespace dn::agent {

std::vector<std::pair<std::string, const nn::Adam*>> PolicyLearner::optimizers() const {
  std::vector<std::pair<std::string, const nn::Adam*>> out;
  for (const auto& [name, adam] : const_cast<PolicyLearner*>(this)->optimizers()) out.emplace_back(name, adam);
  return out;
}

nn::Var PolicyLearner::observation_features(nn::Var) const {
  fail(DN_EINVAL, std::string("the ") + kind() + " learner has no observation encoder of its own");
}

// The one factory of policy learners: a new learner is a new entry here.
std::unique_ptr<PolicyLearner> make_policy_learner(const PolicyConfig& config, const model::WorldModelFamily* family,
                                                   int64_t state_size, int64_t action_dim, Rng& init) {
  if (config.kind == "backprop") {
    if (!family) fail(DN_EINVAL, "policy.kind=backprop learns through a world model's dynamics: model.kind=state has none");
    return std::make_unique<DynamicsBackprop>(*family, config, init);
  }
  if (config.kind == "pisac") {
    if (family) fail(DN_EINVAL, "policy.kind=pisac learns its own pixel encoder: it needs model.kind=pisac (no world model)");
    auto learner = std::make_unique<Pisac>(action_dim, config.pisac, init);
    if (learner->observation_size() != state_size)
      fail(DN_EINVAL, "pisac observes stacks of " + std::to_string(learner->observation_size()) + " values, the env gives " +
                          std::to_string(state_size));
    return learner;
  }
  if (config.kind == "curl" || config.kind == "dbc") {
    if (family)
      fail(DN_EINVAL, "policy.kind=" + config.kind + " learns its own pixel encoder: it needs model.kind=" + config.kind + " (no world model)");
    std::unique_ptr<PixelSac> learner;
    if (config.kind == "curl")
      learner = std::make_unique<Curl>(action_dim, config.curl, init);
    else
      learner = std::make_unique<Dbc>(action_dim, config.dbc, init);
    if (learner->observation_size() != state_size)
      fail(DN_EINVAL, config.kind + " observes stacks of " + std::to_string(learner->observation_size()) + " values, the env gives " +
                          std::to_string(state_size));
    return learner;
  }
  if (config.kind == "sac")
    return family ? std::make_unique<LatentSac>(*family, config.sac, init)
                  : std::make_unique<LatentSac>(state_size, action_dim, config.sac, init);
  fail(DN_EINVAL, "unknown policy.kind '" + config.kind + "' (backprop, sac, curl, dbc, pisac)");
}

}  // namespace dn::agent
