// The rssm family of world models behind model/family.h: the Denoised MDP world model (model.kind
// denoised: latents x, y and optionally z) and Dreamer (model.kind dreamer: x alone), one WorldModel
// network and one Adam over all of it (algorithm.md §1-3). Feature groups "x", "y", "z" in that order,
// the absent ones left out; x is the signal.
#pragma once

#include "model/family.h"

namespace dn::model {

class RssmFamily final : public WorldModelFamily {
 public:
  RssmFamily(const FamilyConfig& config, Rng& init);

  const char* family() const override { return "rssm"; }
  const char* kind() const override { return kind_.c_str(); }
  const std::vector<FeatureGroup>& feature_groups() const override { return groups_; }
  int image_size() const override { return model_.config().image_size; }
  int64_t action_dim() const override { return model_.config().action_dim; }

  ModelStep step(nn::Tape& tape, const SequenceBatch& batch, Rng& rng, bool update) override;

  nn::Var imagine_step(nn::Var signal, nn::Var action, Rng& rng) const override;
  nn::Var reward(nn::Var signal) const override { return model_.reward_x(signal); }
  std::vector<nn::Parameter*> imagination_parameters() const override { return model_.imagination_parameters(); }

  // x and y share one posterior: the filter always computes every group, whatever the scope.
  std::unique_ptr<FilterState> start_episode(FilterScope scope) const override;
  void filter(FilterState& state, const uint8_t* frames, const float* actions, int64_t steps, bool posterior_mean,
              nn::Tape& tape, Rng& rng, float* features) const override;
  void decode(const float* features, int64_t count, uint8_t* images) const override;
  const Encoder& encoder() const override { return model_.encoder(); }

  std::vector<nn::Parameter*> parameters() const override { return model_.parameters(); }
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override { return {{"adam", &optimizer_}}; }

  // The network itself, for the model's own tests and benchmarks (bench/train/model_fit, region_fit).
  const WorldModel& network() const { return model_; }

 private:
  std::string kind_;
  WorldModel model_;
  nn::Adam optimizer_;
  double grad_clip_;
  std::vector<FeatureGroup> groups_;
};

}  // namespace dn::model
