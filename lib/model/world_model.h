// The Denoised MDP world model (algorithm.md §1-2): encoder, x/y/z RSSM, decoder, reward heads r_x and
// r_y, and the variational loss. Dreamer is the same model with one latent (x = 200/30, no y or z).
#pragma once

#include <memory>
#include <vector>

#include "core/rng.h"
#include "model/conv_nets.h"
#include "model/rssm.h"

namespace dn::model {

struct KlWeights {
  double alpha = 1.0, beta_x = 1.0, beta_y = 0.25, beta_z = 0.25;
  double free_nats_x = 3.0, free_nats_y = 0.0, free_nats_z = 0.0;
  double beta_free_nats_x = -1.0;  // < 0: all of beta_x gets free nats (the default strategy)
  // KL balancing (DreamerV2): each KL's gradient is split, `balance` of it training the prior toward a
  // stop-gradient posterior and 1 - balance the posterior toward a stop-gradient prior (same values).
  // 0: off, the plain KL of the paper (both get the whole gradient).
  double balance = 0.0;
};

struct WorldModelConfig {
  LatentSizes sizes;
  int64_t action_dim = 6;
  int image_size = 64;
  int64_t embedding_size = 1024, cnn_depth = 32, decoder_hidden = 1024, reward_hidden = 400;
  float min_std = 0.1f;
  ConvStyle conv_style;  // of the encoder and decoder
  float reward_scale = 1.0f;  // weight of the reward log-likelihood in the loss (1: the paper)
  KlWeights kl;
};

// A batch of chunks, time-major: images [T*B, 3, S, S] floats in [-0.5, 0.5], actions [T, B, A] with
// actions[t] = a_{t-1}, rewards [T, B] with rewards[t] = r_t.
struct SequenceBatch {
  int64_t time = 0, batch = 0;
  std::vector<float> images, actions, rewards;
};

// Scalar terms of the loss, for logging (train/loss/<term>).
struct LossTerms {
  double total = 0, obs_nll = 0, reward_nll = 0, kl_x = 0, kl_y = 0, kl_z = 0, obs_mse = 0, reward_mse = 0;
  // MSE of r_x alone against the reward: the part of the reward the policy (which sees x only) is trained
  // on. Equals reward_mse without y.
  double reward_x_mse = 0;

  LossTerms& operator+=(const LossTerms& o) {  // sums over a training round's updates
    total += o.total, obs_nll += o.obs_nll, reward_nll += o.reward_nll, kl_x += o.kl_x, kl_y += o.kl_y;
    kl_z += o.kl_z, obs_mse += o.obs_mse, reward_mse += o.reward_mse, reward_x_mse += o.reward_x_mse;
    return *this;
  }
};

struct ObserveResult {
  nn::Var loss;
  LossTerms terms;
  std::vector<LatentState> posteriors;  // one per time step, [B, ...]
  double grad_norm = 0;                  // global L2 norm of the gradients before clipping (set by a training step)
};

class WorldModel : public nn::Module {
 public:
  WorldModel(const WorldModelConfig& config, Rng& init);

  // Filter the batch through the RSSM and build the loss (§2). The tape refers to batch.images without
  // copying them: keep the batch alive and unchanged until the tape is cleared.
  ObserveResult observe(nn::Tape& tape, const SequenceBatch& batch, Rng& rng) const;

  nn::Var reward_x(nn::Var x_features) const;  // [N, xf] -> [N, 1]
  nn::Var reward_y(nn::Var y_features) const;
  const Encoder& encoder() const { return *encoder_; }
  const Decoder& decoder() const { return *decoder_; }
  const Transition& transition() const { return *transition_; }
  const WorldModelConfig& config() const { return config_; }
  // Transition and reward parameters of the x part, frozen while the actor learns through them.
  std::vector<nn::Parameter*> imagination_parameters() const;
  int64_t encoder_parameter_count() const { return encoder_->parameter_count(); }

 private:
  WorldModelConfig config_;
  std::unique_ptr<Encoder> encoder_;
  std::unique_ptr<Transition> transition_;
  std::unique_ptr<Decoder> decoder_;
  std::unique_ptr<nn::MLP> reward_x_, reward_y_;
};

// uint8 HWC frames to the model's float CHW in [-0.5, 0.5] (x / 255 - 0.5), `count` frames of S x S.
void frames_to_model_input(const uint8_t* frames, int64_t count, int size, float* out);
// The inverse for decoder outputs: `count` CHW images of `channels` (3, or 1: written to all three) to
// uint8 HWC frames: (value + offset) x 255, rounded and clamped (offset 0.5 for images, 0 for masks).
void model_output_to_frames(const float* images, int64_t count, int64_t channels, int size, float offset, uint8_t* frames);

}  // namespace dn::model
