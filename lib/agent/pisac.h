// PI-SAC without augmentation (Lee et al. 2020; baselines.md §5): SAC on an FRN conv encoder of 3-frame
// stacks that the critic and a predictive-information objective (CEB, the contrastive variant) train. The
// policy learner of model.kind = pisac; it trains on windows of 5 consecutive agent steps o0 .. o4 (chunks
// of train.chunk_length = 5): x0 = o0, x1 = o1, y0 = o3, y1 = o4, the forward encoder sees the 3 actions
// a0 a1 a2, the backward one the rewards r1 r2 r3 (and r2 r3 r4 for the smoothing term); SAC the
// transition (o0, a0, r1, o1).
//
// Per update k (after initial_feature_steps CEB-only updates the SAC step runs first):
//   SAC: f0 = e(x0); a' ~ pi(sg e(x1)); y = r + discount (min Q'(e'(x1), a') - alpha log pi(a'));
//     L_Q = 0.5 (MSE_1 + MSE_2) into the Q nets and e; the actor on sg f0 (from before the critic step)
//     through the updated, frozen Q nets; alpha on mean(log alpha sg(-log pi - H)), H = -A / 2; Polyak of the
//     Q targets and of e' (tau).
//   CEB: z = loc_e + eps, loc_e the first feature_dim outputs of e_head([e(x0), a0]) (BatchNorm in training
//     mode), unit scales; loc_b = b_head([sg b(y0), r0]), loc_b1 likewise on (y1, r1), b an EMA of e
//     (tau_backward, after every CEB step, not trained). I_c = 0.5 |z - loc_b|^2 - 0.5 |z - loc_e|^2, I_yz =
//     log softmax_j(-0.5 |z_i - loc_b,j|^2)[i] + log B, I_c1 with loc_b1; L = mean(beta I_c - I_yz +
//     smoothing beta I_c1) into e, e_head and b_head.
// Networks: the FRN encoder (x / 255, 4 x [Conv 3x3 VALID, 32 filters, strides 2 1 1 1, FRN + TLU],
// Dense -> 50, LayerNorm); e_head, b_head: Dense 128, ReLU, Dense 128, ReLU, Dense 2 x 50 (variance scaling
// 1e-4), BatchNorm; the actor 2 x 256 ReLU to (mean, log std), std = exp, tanh-squashed; Q nets 2 x 256.
// Glorot-uniform kernels, zero biases; every Adam lr 3e-4, eps 1e-8.
#pragma once

#include "agent/pixel_sac.h"

namespace dn::agent {

struct PisacConfig {
  int64_t image_size = 84, frames = 3, feature_dim = 50, conv_filters = 32, conv_layers = 4, hidden = 256;
  int64_t head_hidden = 128;
  double lr = 3e-4, adam_eps = 1e-8, discount = 0.99, tau = 0.005, tau_backward = 0.05;
  double beta = 0.01, smoothing = 0.6;
  int64_t initial_feature_steps = 5000;
};

// Filter response normalisation with a thresholded linear unit, per channel of [N, C, H, W]:
// nu^2 = mean over H, W of x^2; y = max(gamma x / sqrt(nu^2 + eps) + beta, tau); gamma 1, beta 0, tau 0.
class FilterResponseNorm : public nn::Module {
 public:
  explicit FilterResponseNorm(int64_t channels, float eps = 1e-6f);
  nn::Var operator()(nn::Var x) const;

 private:
  nn::Parameter &gamma_, &beta_, &tau_;
  float eps_;
};

// The contrastive CEB loss above for z, loc_e, loc_b, loc_b1 [B, D].
nn::Var ceb_loss(nn::Var z, nn::Var loc_e, nn::Var loc_b, nn::Var loc_b1, double beta, double smoothing);

class Pisac final : public PolicyLearner {
 public:
  Pisac(int64_t action_dim, const PisacConfig& config, Rng& init);
  ~Pisac() override;
  const char* kind() const override { return "pisac"; }
  int64_t action_dim() const override { return action_dim_; }
  // batch: windows of 5 ([5, B, 3F, S, S] pixels, [5, B, A] actions with row t = a_{t-1}, [5, B] rewards
  // with row t = r_t). `rng` draws the SAC samples, then the CEB sample. Metrics "policy/q_loss",
  // "policy/actor_loss", "policy/alpha_loss", "policy/alpha", "grad_norm/critic", "grad_norm/actor" (0 in a
  // CEB-only update), "policy/ceb_loss", "grad_norm/ceb" (the measured norms; nothing is clipped).
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;
  model::Gaussian action_distribution(nn::Var observation) const override;  // [N, 3F * S * S] stacks
  int64_t observation_feature_size() const override { return config_.feature_dim; }
  nn::Var observation_features(nn::Var observation) const override;
  std::vector<nn::Parameter*> observation_feature_parameters() const override;  // the online encoder
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const override;
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override;

  int64_t observation_size() const { return 3 * config_.frames * config_.image_size * config_.image_size; }
  int64_t updates() const { return ceb_heads_opt_->steps(); }  // the CEB step runs every update

 private:
  class Encoder;
  class Head;
  model::Gaussian policy(nn::Var features) const;
  nn::Var q_value(const nn::MLP& q, nn::Var features, nn::Var action) const;

  PisacConfig config_;
  int64_t action_dim_;
  double target_entropy_;
  std::unique_ptr<Encoder> encoder_, encoder_target_, encoder_backward_;
  std::unique_ptr<Head> forward_head_, backward_head_;
  std::unique_ptr<nn::MLP> actor_, q1_, q2_, q1_target_, q2_target_;
  std::unique_ptr<nn::Parameter> log_alpha_;
  std::unique_ptr<nn::Adam> q1_opt_, q2_opt_, critic_encoder_opt_, actor_opt_, alpha_opt_;
  std::unique_ptr<nn::Adam> ceb_encoder_opt_, ceb_heads_opt_, ceb_backward_head_opt_;
  std::vector<float> pixels_, window_actions_, window_rewards_;
};

}  // namespace dn::agent
