#include "model/conv_nets.h"

#include <string>

#include "core/error.h"

namespace dn::model {

using nn::Var;

namespace {

// A hidden layer's output: without a norm, the activation (ReLU fused into the op; ELU after it); with
// one, the layer's linear output, the norm, then the activation.
template <class Layer>
Var hidden_layer(const Layer& layer, const nn::ChannelNorm* norm, Var x, ConvActivation act) {
  if (!norm) return act == ConvActivation::relu ? layer(x, nn::Activation::relu) : nn::elu(layer(x, nn::Activation::none));
  const Var h = (*norm)(layer(x, nn::Activation::none));
  return act == ConvActivation::relu ? nn::relu(h) : nn::elu(h);
}

}  // namespace

Encoder::Encoder(int image_size, int64_t depth, int64_t embedding_size, Rng& init, ConvStyle style)
    : embedding_size_(embedding_size), style_(style) {
  if (image_size != 64 && image_size != 96) fail(DN_EINVAL, "encoder: image size must be 64 or 96");
  const int64_t channels[5] = {3, depth, 2 * depth, 4 * depth, 8 * depth};
  for (int i = 0; i < 4; ++i) convs_.push_back(std::make_unique<nn::Conv2d>(channels[i], channels[i + 1], 4, 2, init));
  if (image_size == 96) convs_.push_back(std::make_unique<nn::Conv2d>(8 * depth, 8 * depth, 3, 1, init));
  flat_ = 8 * depth * 2 * 2;  // 64: 31, 14, 6, 2; 96: 47, 22, 10, 4, then 2
  out_ = std::make_unique<nn::Linear>(flat_, embedding_size, init);
  for (size_t i = 0; i < convs_.size(); ++i) register_module("conv" + std::to_string(i), *convs_[i]);
  register_module("out", *out_);
  if (style.channel_norm)
    for (size_t i = 0; i < convs_.size(); ++i) {
      norms_.push_back(std::make_unique<nn::ChannelNorm>(convs_[i]->bias.value.numel()));
      register_module("norm" + std::to_string(i), *norms_.back());
    }
}

Var Encoder::operator()(Var images) const {
  Var h = images;
  for (size_t i = 0; i < convs_.size(); ++i) h = hidden_layer(*convs_[i], norms_.empty() ? nullptr : norms_[i].get(), h, style_.activation);
  return (*out_)(nn::reshape(h, nn::Shape{h.shape()[0], flat_}));
}

Decoder::Decoder(int image_size, int64_t feature_size, int64_t hidden, int64_t depth, Rng& init, int64_t out_channels,
                 ConvStyle style)
    : hidden_(hidden), style_(style) {
  if (image_size != 64 && image_size != 96) fail(DN_EINVAL, "decoder: image size must be 64 or 96");
  in_ = std::make_unique<nn::Linear>(feature_size, hidden, init);
  struct Layer { int64_t in, out, kernel; int stride; };
  std::vector<Layer> layers;
  if (image_size == 64)  // 1 -> 5 -> 13 -> 30 -> 64
    layers = {{hidden, 4 * depth, 5, 2}, {4 * depth, 2 * depth, 5, 2}, {2 * depth, depth, 6, 2}, {depth, out_channels, 6, 2}};
  else  // 1 -> 3 -> 9 -> 21 -> 46 -> 96
    layers = {{hidden, 4 * depth, 3, 1}, {4 * depth, 4 * depth, 5, 2}, {4 * depth, 2 * depth, 5, 2},
              {2 * depth, depth, 6, 2}, {depth, out_channels, 6, 2}};
  for (const auto& l : layers) deconvs_.push_back(std::make_unique<nn::ConvTranspose2d>(l.in, l.out, l.kernel, l.stride, init));
  register_module("in", *in_);
  for (size_t i = 0; i < deconvs_.size(); ++i) register_module("deconv" + std::to_string(i), *deconvs_[i]);
  if (style.channel_norm) {
    norms_.push_back(std::make_unique<nn::ChannelNorm>(hidden));
    register_module("norm_in", *norms_.back());
    for (size_t i = 0; i + 1 < deconvs_.size(); ++i) {
      norms_.push_back(std::make_unique<nn::ChannelNorm>(layers[i].out));
      register_module("norm" + std::to_string(i), *norms_.back());
    }
  }
}

Var Decoder::operator()(Var features) const {
  // The conv head starts with an activation on the Linear's output (unlike Dreamer TF).
  const auto norm = [&](size_t i) { return norms_.empty() ? nullptr : norms_[i].get(); };
  Var h = nn::reshape(hidden_layer(*in_, norm(0), features, style_.activation), nn::Shape{features.shape()[0], hidden_, 1, 1});
  for (size_t i = 0; i + 1 < deconvs_.size(); ++i) h = hidden_layer(*deconvs_[i], norm(i + 1), h, style_.activation);
  h = (*deconvs_.back())(h, nn::Activation::none);
  return h;
}

}  // namespace dn::model
