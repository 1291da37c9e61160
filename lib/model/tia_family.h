// The tia family behind model/family.h (model.kind tia; tia.md): the TIA networks (model/tia.h), their
// losses and the four model-side Adams of the official code, each clipping its own group (§6):
//   task        task encoder, task RSSM, task reward head           L_task
//   distractor  distractor encoder, distractor RSSM, only-decoder   L_dis
//   decode      task and distractor mask decoders, the mask conv    L_dec = L_task + L_dis
//   adversary   the adversarial reward head                         its own NLL on sg(f-), 20 steps first
// Feature groups "task" (the signal, acting and the policy learners' input) and "distractor" (noise).
// Acting filters the task branch only (start_episode(FilterScope::signal)).
#pragma once

#include "model/family.h"
#include "model/tia.h"

namespace dn::model {

class TiaFamily final : public WorldModelFamily {
 public:
  TiaFamily(const FamilyConfig& config, Rng& init);

  const char* family() const override { return "tia"; }
  const char* kind() const override { return "tia"; }
  const std::vector<FeatureGroup>& feature_groups() const override { return groups_; }
  int image_size() const override { return net_.config().image_size; }
  int64_t action_dim() const override { return net_.config().action_dim; }

  // With `update`: forward both branches, then the adversarial head's reward_opt_iters Adam steps on the
  // stop-gradient distractor features, then one backward of L_dec in which the features' paths into the
  // mask decoders carry half of their gradient (so the task group gets exactly d L_task, the distractor
  // group d L_dis and the decoders d L_dec = 2 d(-LL_joint), as the official persistent tape), then each
  // group clipped at grad_clip and stepped.
  ModelStep step(nn::Tape& tape, const SequenceBatch& batch, Rng& rng, bool update) override;

  nn::Var imagine_step(nn::Var signal, nn::Var action, Rng& rng) const override;
  nn::Var reward(nn::Var signal) const override { return net_.task_reward(signal); }
  std::vector<nn::Parameter*> imagination_parameters() const override;

  std::unique_ptr<FilterState> start_episode(FilterScope scope) const override;
  void filter(FilterState& state, const uint8_t* frames, const float* actions, int64_t steps, bool posterior_mean,
              nn::Tape& tape, Rng& rng, float* features) const override;
  void decode(const float* features, int64_t count, uint8_t* images) const override;
  // "signal": the task stream mu+, "noise": the distractor stream mu- (both before the mask, as the
  // paper's figures), "mask": m as gray, "noise_only": the distractor-only decoder's image.
  std::vector<DecodeView> decode_views() const override;
  void decode_view(size_t view, const float* features, int64_t steps, uint8_t* images) const override;
  const Encoder& encoder() const override { return net_.task_encoder; }

  std::vector<nn::Parameter*> parameters() const override { return net_.parameters(); }
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override;

  const TiaNetwork& network() const { return net_; }

 private:
  // Feature rows [n, feature_size()] as the task and distractor features.
  std::pair<nn::Var, nn::Var> split_groups(nn::Var rows) const;

  TiaNetwork net_;
  TiaWeights weights_;
  double grad_clip_;
  std::vector<nn::Parameter*> task_params_, distractor_params_, decode_params_, adversary_params_;
  nn::Adam task_opt_, distractor_opt_, decode_opt_, adversary_opt_;
  nn::Tape adversary_tape_;
  std::vector<FeatureGroup> groups_;
};

}  // namespace dn::model
