// The networks of TIA (Task Informed Abstractions, Fu et al. 2021; tia.md): two independent latent MDPs,
// a task one and a distractor one, each an action-conditioned single-latent RSSM with its own encoder,
// whose images are composed in pixel space by a learned mask; a distractor-only decoder; the task reward
// head; and the adversarial reward head on the distractor latent. Modules as the Denoised MDP paper ran
// TIA (tia.md §9.2: DMDP-style encoder with a final Linear, decoder Linear + ReLU, features [h, s]).
#pragma once

#include <memory>

#include "model/conv_nets.h"
#include "model/rssm.h"
#include "model/world_model.h"

namespace dn::model {

// The loss weights of TIA that the RSSM family has no counterpart for (tia.md §0, §5).
struct TiaWeights {
  double free_nats = 3.0;                // on each branch's batch-mean KL (Dreamer-TF style, §5.1)
  double kl_scale = 1.0, distractor_kl_scale = 1.0;
  double adversarial_scale = 20000.0;    // lambda_Radv: weight of +LL(r; R-(f-)) in the distractor loss
  double distractor_recon_scale = 1.5;   // lambda_Os: weight of the distractor-only reconstruction
  int reward_opt_iters = 20;             // Adam steps of the adversarial head per update, on the same batch
  double reward_lr = 6e-4;               // its Adam's learning rate
};

// The composed reconstruction and its parts, [N, 3, S, S] each (mask [N, 1, S, S], in (0, 1)).
struct TiaImages {
  nn::Var joint, task, distractor, mask;
};

class TiaNetwork : public nn::Module {
 public:
  // config.sizes.x: the task RSSM, config.sizes.y: the distractor RSSM (z must be 0); the encoder, decoder
  // and reward widths apply to both branches.
  TiaNetwork(const WorldModelConfig& config, Rng& init);

  const WorldModelConfig& config() const { return config_; }
  LatentSizes task_sizes() const { return {config_.sizes.x_belief, config_.sizes.x_state, 0, 0, 0, 0}; }
  LatentSizes distractor_sizes() const { return {config_.sizes.y_belief, config_.sizes.y_state, 0, 0, 0, 0}; }

  // mu_joint = m * mu+ + (1 - m) * mu-, m = sigmoid(conv1x1([c+, c-])) (tia.md §3); features [N, F+], [N, F-].
  TiaImages compose(nn::Var task_features, nn::Var distractor_features) const;

  Encoder task_encoder, distractor_encoder;
  Transition task_transition, distractor_transition;
  Decoder task_decoder, distractor_decoder;  // 6 channels: RGB mean and 3 mask-feature channels
  Decoder distractor_only_decoder;           // 3 channels
  nn::Conv2d mask;                           // [c+, c-] (6) -> 1, kernel 1
  nn::MLP task_reward, adversarial_reward;

 private:
  WorldModelConfig config_;
};

}  // namespace dn::model
