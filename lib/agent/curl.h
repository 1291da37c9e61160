// CURL (Laskin et al. 2020; baselines.md §4): SAC on a pixel encoder trained by the critic's loss and by a
// bilinear InfoNCE between two random crops of the same stacked frames, the key encoder a momentum copy.
// The policy learner of model.kind = curl: it has no world model and learns from replayed transitions of
// 3-frame stacks (agent/frame_stack.h) rendered at image_size and cropped to crop_size.
//
// One update on B transitions (o, a, r, o'), each stack cropped three times independently (uniform offsets
// in [0, image_size - crop_size) per axis, one pair per sample for all its channels): the anchor (also the
// RL observation), the positive, and o':
//   1. critic: y = r + discount (min Q'(f'(o'), a') - alpha log pi(a'|o')), a' ~ pi(.|o'), no gradient;
//      L = MSE(Q1(f(o), a), y) + MSE(Q2(...), y), into the Q nets and the critic encoder f; one step.
//   2. every actor_update_interval updates: the actor on f_a(o) = its own head on f's conv features,
//      detached; L = mean(alpha log pi(a~|o) - min Q(sg f(o), a~)); then alpha on mean(alpha sg(-log pi - H)).
//   3. every target_update_interval updates: Polyak of the Q targets (tau_q) and of the target encoder f'
//      (tau_encoder), which is also the contrastive key encoder.
//   4. every update: logits_ij = f(anchor_i)^T W f'(positive_j); L = cross-entropy(logits, i); the encoder
//      Adam steps f and the contrastive Adam steps W and, with double_contrastive_step (the official code's
//      quirk, its issues #20 and #28), f a second time with its own moments.
// Actions: tanh of the actor's Gaussian on the centre crop (offset (image_size - crop_size) / 2).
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

struct CurlConfig {
  int64_t image_size = 100, crop_size = 84, frames = 3;
  int64_t feature_dim = 50, conv_layers = 4, conv_filters = 32, hidden = 1024;
  double actor_lr = 1e-3, critic_lr = 1e-3, encoder_lr = 1e-3, alpha_lr = 1e-4, alpha_beta1 = 0.5, adam_eps = 1e-8;
  double init_alpha = 0.1, discount = 0.99, tau_q = 0.01, tau_encoder = 0.05;
  int64_t actor_update_interval = 2, target_update_interval = 2;
  double log_std_min = -10.0, log_std_max = 2.0;
  bool double_contrastive_step = true;
};

// The SAC-AE/CURL encoder's convolutions: x / 255, Conv(3F -> filters, k3, s2), then (layers - 1) x
// Conv(filters, k3, s1), VALID, ReLU each; flattened. Initialised delta-orthogonal (zero kernels but an
// orthogonal centre tap, gain sqrt 2; zero bias).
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

// Bilinear InfoNCE: logits [B, B] = anchors [B, D] W [D, D] keys^T, cross-entropy with target i per row
// (the row maximum taken out first, which changes neither value nor gradient). Mean over rows.
nn::Var bilinear_info_nce(nn::Var anchors, nn::Var w, nn::Var keys);

// Random crops of stacks [N, C, S, S] uint8 to [N, C, crop, crop] floats (0..255): sample n at offset
// (dy[n], dx[n]).
void crop_stacks(const uint8_t* stacks, int64_t n, int64_t channels, int64_t side, int64_t crop, const int* dy,
                 const int* dx, float* out);

class Curl final : public PolicyLearner {
 public:
  Curl(int64_t action_dim, const CurlConfig& config, Rng& init);
  ~Curl() override;

  const char* kind() const override { return "curl"; }
  int64_t action_dim() const override { return action_dim_; }
  // batch.pixels holds [2, B, 3F, S, S] stacks (row 0: o, row 1: o'), batch.actions [2, B, A] (row 1: a),
  // batch.rewards [2, B] (row 1: r). Metrics "policy/q_loss", "policy/actor_loss", "policy/alpha",
  // "policy/curl_loss", "policy/curl_accuracy", ... `rng` draws the crops, then the SAC samples.
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;
  // observation: uncropped stacks [N, 3F * S * S] (0..255); the actor on their centre crops.
  model::Gaussian action_distribution(nn::Var observation) const override;
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const override;
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override;

  int64_t observation_size() const { return 3 * config_.frames * config_.image_size * config_.image_size; }
  int64_t updates() const { return q1_opt_->steps(); }
  const CurlConfig& config() const { return config_; }
  nn::Parameter& bilinear() const { return *w_; }

 private:
  nn::Var critic_features(nn::Var crops, bool detach_conv) const;
  nn::Var target_features(nn::Var crops) const;
  nn::Var actor_features(nn::Var crops) const;  // its head on the critic's conv, detached
  nn::Var q_value(const nn::MLP& q, nn::Var features, nn::Var action) const;

  CurlConfig config_;
  int64_t action_dim_;
  double target_entropy_;
  std::unique_ptr<PixelConvTrunk> conv_, conv_target_;
  std::unique_ptr<PixelFeatureHead> critic_head_, critic_head_target_, actor_head_;
  std::unique_ptr<SacPolicyHead> actor_;
  std::unique_ptr<nn::MLP> q1_, q2_, q1_target_, q2_target_;
  std::unique_ptr<nn::Parameter> w_, log_alpha_;
  // The critic Adam over the Q nets and the critic encoder is one Adam per part (their names coincide;
  // Adam acts on each element alone, so this is the same update).
  std::unique_ptr<nn::Adam> q1_opt_, q2_opt_, critic_encoder_opt_, actor_opt_, alpha_opt_;
  std::unique_ptr<nn::Adam> encoder_opt_, curl_encoder_opt_, curl_w_opt_;
  std::vector<float> crops_;
  std::vector<int> offsets_;
};

}  // namespace dn::agent
