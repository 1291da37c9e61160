// DBC, Deep Bisimulation for Control (Zhang et al. 2021; baselines.md §3): the pixel SAC core
// (agent/pixel_sac.h) on uncropped 84x84 stacks, its encoder also trained so that latent distances match a
// bisimulation metric of rewards and learned transitions. The policy learner of model.kind = dbc.
//
// One update on B transitions (o, a, r, o'), in the official order:
//   1. critic_step of the core;
//   2. with the just-updated encoder f: h = f(o), (mu, sigma) = T([h, a]) (a probabilistic transition
//      model: Linear 512, LayerNorm, ReLU; mu and sigma = 1e-4 + (10 - 1e-4) sigmoid(.) heads), h' = sg f(o');
//      L_T = mean(0.5 ((mu - h') / sigma)^2 + log sigma); z = mu + sigma eps; L_R = MSE(R(z), r), R a Linear
//      512, LayerNorm, ReLU, Linear 1 reward decoder;
//   3. bisimulation over a random pairing p of the batch, per latent dimension:
//      L_B = mean((Huber(h_i - h_p(i)) - Huber(r_i - r_p(i)) - discount sqrt((mu_i - mu_p(i))^2 +
//      (sigma_i - sigma_p(i))^2))^2), mu and sigma without gradient;
//   4. one backward of bisim_coef L_B + L_T + L_R: the encoder Adam steps f, the decoder Adams T and R
//      (with weight decay);
//   5. actor_step and update_targets of the core at their intervals.
// Chosen where the spec leaves it open: the probabilistic transition model (the `ensemble` of the video
// runs is not built), no burst of 1000 updates at the first training step (the trainer's rounds instead).
#pragma once

#include "agent/pixel_sac.h"

namespace dn::agent {

struct DbcConfig : PixelSacConfig {
  double encoder_lr = 1e-3, decoder_lr = 1e-3, decoder_weight_decay = 1e-7, bisim_coef = 0.5;
  int64_t transition_hidden = 512;
};

// Huber (smooth L1 with beta 1) per element: 0.5 x^2 for |x| < 1, |x| - 0.5 beyond.
nn::Var huber(nn::Var x);

// The bisimulation loss of step 3 for latents h [B, F] (with gradient), rewards [B] and the transition
// model's mu, sigma [B, F] (values only), pairing row i with row perm[i].
nn::Var bisimulation_loss(nn::Var h, const float* rewards, const float* mu, const float* sigma, const std::vector<int>& perm,
                          double discount);

class ProbabilisticTransition : public nn::Module {
 public:
  ProbabilisticTransition(int64_t feature_dim, int64_t action_dim, int64_t hidden, Rng& init);
  std::pair<nn::Var, nn::Var> operator()(nn::Var features_and_action) const;  // mu, sigma [N, F]

 private:
  std::unique_ptr<nn::Linear> fc_, mu_, sigma_;
  std::unique_ptr<nn::ChannelNorm> norm_;
};

class RewardDecoder : public nn::Module {
 public:
  RewardDecoder(int64_t feature_dim, int64_t hidden, Rng& init);
  nn::Var operator()(nn::Var latent) const;  // [N, 1]

 private:
  std::unique_ptr<nn::Linear> fc_, out_;
  std::unique_ptr<nn::ChannelNorm> norm_;
};

class Dbc final : public PixelSac {
 public:
  Dbc(int64_t action_dim, const DbcConfig& config, Rng& init);  // draws the core's, then T, then R
  const char* kind() const override { return "dbc"; }
  // batch as Curl's. Metrics: the core's and "policy/transition_loss", "policy/reward_loss",
  // "policy/bisim_loss". `rng` draws the SAC samples, the pairing, and the transition samples.
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;

 private:
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> extra_groups() const override;
  std::vector<std::pair<std::string, nn::Adam*>> extra_optimizers() override;

  DbcConfig dbc_;
  std::unique_ptr<ProbabilisticTransition> transition_;
  std::unique_ptr<RewardDecoder> reward_;
  std::unique_ptr<nn::Adam> encoder_opt_, transition_opt_, reward_opt_;
  std::vector<float> mu_, sigma_;
};

}  // namespace dn::agent
