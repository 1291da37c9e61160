// The model-free pixel SAC core of CURL and DBC (baselines.md §3-4; the SAC-AE lineage): SAC on a pixel
// encoder of stacked frames that the critic's loss trains, with the actor's own head on the critic's
// (detached) conv features and a target critic, encoder included. A method adds its own loss on the encoder
// (CURL: a contrastive one; DBC: bisimulation with a transition and reward model) in update().
//
// Per update, as the official codes order it (each method calls these in its own order):
//   critic_step: y = r + discount (min Q'(f'(o'), a') - alpha log pi(a'|o')), a' ~ pi(.|o'), no gradient;
//     L = MSE(Q1(f(o), a), y) + MSE(Q2(f(o), a), y) into the Q nets and the critic encoder f; one step.
//   actor_step (every actor_update_interval updates): L = mean(alpha log pi(a~|o) - min Q(sg f(o), a~)) on the
//     actor's head over f's conv features, detached; then alpha on mean(alpha sg(-log pi - H)), H = -A.
//   update_targets (every target_update_interval updates): Polyak of the Q targets (tau_q) and the target
//     encoder (tau_encoder).
// Observations are crops of [3F, S, S] stacks (crop = S: none); acting uses the centre crop.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "agent/policy_learner.h"
#include "agent/sac.h"
#include "nn/modules.h"

namespace dn::agent {

struct PixelSacConfig {
  int64_t image_size = 100, crop_size = 84, frames = 3;
  int64_t feature_dim = 50, conv_layers = 4, conv_filters = 32, hidden = 1024;
  double actor_lr = 1e-3, critic_lr = 1e-3, alpha_lr = 1e-4, alpha_beta1 = 0.5, adam_eps = 1e-8;
  double init_alpha = 0.1, discount = 0.99, tau_q = 0.01, tau_encoder = 0.05;
  int64_t actor_update_interval = 2, target_update_interval = 2;
  double log_std_min = -10.0, log_std_max = 2.0;
};

// The encoder's convolutions: x / 255, Conv(3F -> filters, k3, s2), then (layers - 1) x Conv(filters, k3,
// s1), VALID, ReLU each; flattened. Initialised delta-orthogonal (zero kernels but an orthogonal centre
// tap, gain sqrt 2; zero bias).
class PixelConvTrunk : public nn::Module {
 public:
  PixelConvTrunk(int64_t in_channels, int64_t filters, int64_t layers, Rng& init);
  nn::Var operator()(nn::Var pixels) const;  // [N, 3F, S, S] in [0, 255] -> [N, filters * s * s]
  static int64_t output_side(int64_t image_side, int64_t layers);

 private:
  std::vector<std::unique_ptr<nn::Conv2d>> convs_;
};

// Linear(flat -> feature_dim) (orthogonal, zero bias) and LayerNorm (eps 1e-5), no tanh.
class PixelFeatureHead : public nn::Module {
 public:
  PixelFeatureHead(int64_t in, int64_t feature_dim, Rng& init);
  nn::Var operator()(nn::Var flat) const;

 private:
  std::unique_ptr<nn::Linear> fc_;
  std::unique_ptr<nn::ChannelNorm> norm_;
};

// Crops of stacks [N, C, S, S] uint8 to [N, C, crop, crop] floats (0..255): sample n at (dy[n], dx[n]).
void crop_stacks(const uint8_t* stacks, int64_t n, int64_t channels, int64_t side, int64_t crop, const int* dy,
                 const int* dx, float* out);

class PixelSac : public PolicyLearner {
 public:
  ~PixelSac() override;
  int64_t action_dim() const override { return action_dim_; }
  // observation: uncropped stacks [N, 3F * S * S] (0..255); the actor on their centre crops.
  model::Gaussian action_distribution(nn::Var observation) const override;
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const override;
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override;
  // The critic encoder's features (the representation the method learns) of the centre crops.
  int64_t observation_feature_size() const override { return config_.feature_dim; }
  nn::Var observation_features(nn::Var observation) const override;
  std::vector<nn::Parameter*> observation_feature_parameters() const override;  // the conv trunk and critic head

  int64_t observation_size() const { return 3 * config_.frames * config_.image_size * config_.image_size; }
  int64_t updates() const { return q1_opt_->steps(); }  // Q1's Adam steps once per update
  const PixelSacConfig& pixel_config() const { return config_; }

 protected:
  // Draws, from `init`: the critic encoder, the actor's head, the actor, Q1, Q2 (then the method its own).
  PixelSac(int64_t action_dim, const PixelSacConfig& config, Rng& init);
  nn::Var centre_crops(nn::Var observation) const;  // uncropped stacks [N, 3F * S * S] -> [N, 3F, K, K]

  // `count` independent crops of every observation of the batch's row 0, then one of row 1 (uniform
  // offsets in [0, S - crop) per axis, as the official codes draw them, one pair per sample and crop; none
  // when crop = S), drawn from rng.
  // crops(k) is the k-th of them, crops(count) the next observations'.
  void crop_batch(const PolicyBatch& batch, int count, Rng& rng);
  nn::Var crops(nn::Tape& tape, int k) const;
  nn::Var critic_features(nn::Var crops, bool detach_conv) const;
  nn::Var target_features(nn::Var crops) const;
  nn::Var actor_features(nn::Var crops) const;  // its head on the critic's conv, detached
  // Whether update k (updates() when it starts) runs the actor and alpha steps, and the target step.
  bool actor_step_due(int64_t k) const { return k % config_.actor_update_interval == 0; }
  bool target_step_due(int64_t k) const { return k % config_.target_update_interval == 0; }

  // The steps above; metrics appended ("policy/q_loss", "policy/actor_loss", ...). alpha is read once per
  // update, before any step.
  void critic_step(nn::Tape& tape, nn::Var obs, nn::Var next_obs, const PolicyBatch& batch, float alpha, Rng& rng,
                   model::Metrics& metrics);
  // Without `due` only its metrics, zero (every update reports the same names in the same order). With
  // `critic_features` (and `due`) it is set to the critic features of obs on this step's conv forward,
  // with their gradient path (the actor's losses reach neither), for a later loss on the same tape: the
  // same values as critic_features(obs, false) until the encoder's next optimiser step, one conv forward
  // fewer (CURL's contrastive step).
  void actor_step(bool due, nn::Tape& tape, nn::Var obs, float alpha, Rng& rng, model::Metrics& metrics,
                  nn::Var* critic_features = nullptr);
  void update_targets();
  float alpha() const;
  void check_batch(const PolicyBatch& batch, const char* method) const;

  // A method's own parameters and optimisers, listed after the core's.
  virtual std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> extra_groups() const = 0;
  virtual std::vector<std::pair<std::string, nn::Adam*>> extra_optimizers() = 0;
  std::vector<nn::Parameter*> encoder_parameters() const;  // the critic encoder: conv and its head
  std::unique_ptr<nn::Adam> adam(std::vector<nn::Parameter*> params, double lr, double beta1 = 0.9, double weight_decay = 0) const;

  PixelSacConfig config_;
  int64_t action_dim_;
  double target_entropy_;
  std::unique_ptr<PixelConvTrunk> conv_, conv_target_;
  std::unique_ptr<PixelFeatureHead> critic_head_, critic_head_target_, actor_head_;
  std::unique_ptr<SacPolicyHead> actor_;
  std::unique_ptr<nn::MLP> q1_, q2_, q1_target_, q2_target_;
  std::unique_ptr<nn::Parameter> log_alpha_;
  // The critic Adam over the Q nets and the critic encoder is one Adam per part (their names coincide;
  // Adam acts on each element alone, so this is the same update).
  std::unique_ptr<nn::Adam> q1_opt_, q2_opt_, critic_encoder_opt_, actor_opt_, alpha_opt_;

 private:
  std::vector<float> crops_;
  std::vector<int> offsets_;
  int64_t crop_batch_ = 0;
};

}  // namespace dn::agent
