// Latent-space SAC (policy.kind = sac; algorithm.md §4b, baselines.md §1): one SAC step per world-model
// step on the transitions of the trained batch's posterior. For t = 0..T-2 and every chunk b: state the
// signal features at t, action a_t, reward the family's signal reward head (mean) at t + 1, next state
// the features at t + 1, never terminal; (T - 1) x B transitions per update, no latent replay.
#pragma once

#include "agent/policy_learner.h"
#include "agent/sac.h"

namespace dn::agent {

class LatentSac final : public PolicyLearner {
 public:
  LatentSac(const model::WorldModelFamily& world_model, const SacConfig& config, Rng& init);

  const char* kind() const override { return "sac"; }
  int64_t action_dim() const override { return sac_.action_dim(); }
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;
  model::Gaussian action_distribution(nn::Var signal) const override { return sac_.actor().distribution(signal); }
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const override {
    return sac_.parameter_groups();
  }
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override { return sac_.optimizers(); }

  const Sac& sac() const { return sac_; }

 private:
  const model::WorldModelFamily& world_model_;
  Sac sac_;
  std::vector<float> rewards_;  // of the current update's transitions
};

}  // namespace dn::agent
