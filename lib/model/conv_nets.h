// The convolutional encoder and decoder of Denoised MDP (algorithm.md §1.5-1.6), for 64x64 and 96x96.
#pragma once

#include <memory>
#include <vector>

#include "core/rng.h"
#include "nn/modules.h"

namespace dn::model {

// 4 x (Conv k4 s2 + ReLU) with depth k, 2k, 4k, 8k (96x96: one more Conv k3 s1 + ReLU), flatten, then a
// Linear to the embedding with no activation. Input [N, 3, S, S] in [-0.5, 0.5]; output [N, E].
// The convolutions' activation: ReLU in the paper's code; ELU in DreamerV2's conv nets.
enum class ConvActivation { relu, elu };
// How each hidden layer of the conv nets ends: its activation, and optionally a ChannelNorm before it
// (DreamerV3's LayerNorm over channels; every layer but the encoder's last Linear and the decoder's last
// transposed conv).
struct ConvStyle {
  ConvActivation activation = ConvActivation::relu;
  bool channel_norm = false;
};

class Encoder : public nn::Module {
 public:
  Encoder(int image_size, int64_t depth, int64_t embedding_size, Rng& init, ConvStyle style = {});
  nn::Var operator()(nn::Var images) const;
  int64_t embedding_size() const { return embedding_size_; }

 private:
  std::vector<std::unique_ptr<nn::Conv2d>> convs_;
  std::vector<std::unique_ptr<nn::ChannelNorm>> norms_;  // one per conv, or none
  std::unique_ptr<nn::Linear> out_;
  int64_t embedding_size_, flat_;
  ConvStyle style_;
};

// Linear(F -> hidden), ReLU, reshape to [hidden, 1, 1], then transposed convs (ReLU between, none at
// the end) up to [N, 3, S, S]: the mean of a unit-variance Gaussian per pixel.
class Decoder : public nn::Module {
 public:
  // out_channels: 3 (the mean image) unless a caller composes its output itself.
  Decoder(int image_size, int64_t feature_size, int64_t hidden, int64_t depth, Rng& init, int64_t out_channels = 3,
          ConvStyle style = {});
  nn::Var operator()(nn::Var features) const;

 private:
  std::unique_ptr<nn::Linear> in_;
  std::vector<std::unique_ptr<nn::ConvTranspose2d>> deconvs_;
  std::vector<std::unique_ptr<nn::ChannelNorm>> norms_;  // after in_ and every deconv but the last, or none
  int64_t hidden_;
  ConvStyle style_;
};

}  // namespace dn::model
