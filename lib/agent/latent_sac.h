// SAC on a batch of chunks (policy.kind = sac). Latent SAC (algorithm.md §4b, baselines.md §1): one SAC
// step per world-model step on the transitions of the trained batch's posterior. For t = 0..T-2 and
// every chunk b: state the signal features at t, action a_t, reward the family's signal reward head
// (mean) at t + 1, next state the features at t + 1, never terminal; (T - 1) x B transitions per
// update, no latent replay. Without a world model (state SAC, baselines.md §2) the states are the env's
// and the reward is the env's r_{t+1}; DMC episodes end only at their time limit, which is not terminal.
#pragma once

#include "agent/policy_learner.h"
#include "agent/sac.h"

namespace dn::agent {

class LatentSac final : public PolicyLearner {
 public:
  LatentSac(const model::WorldModelFamily& world_model, const SacConfig& config, Rng& init);
  LatentSac(int64_t state_size, int64_t action_dim, const SacConfig& config, Rng& init);  // state SAC

  const char* kind() const override { return "sac"; }
  int64_t action_dim() const override { return sac_.action_dim(); }
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;
  model::Gaussian action_distribution(nn::Var signal) const override { return sac_.actor().distribution(signal); }
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const override {
    return sac_.parameter_groups();
  }
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override { return sac_.optimizers(); }
  void set_gradient_sync(nn::GradientSync* sync) override {
    gradient_sync_ = sync;
    sac_.set_gradient_sync(sync);
  }

  const Sac& sac() const { return sac_; }

 private:
  const model::WorldModelFamily* world_model_;  // null: the env's states and rewards
  Sac sac_;
  std::vector<float> rewards_;  // of the current update's transitions
};

}  // namespace dn::agent
