// Layers with named parameters and PyTorch's default initialisation (algorithm.md §1.10).
// Parameter names are hierarchical: a module registered as "encoder" whose child "conv0" owns "weight"
// gives "encoder.conv0.weight". Children must be registered after they are built (bottom-up).
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/rng.h"
#include "nn/ops.h"

namespace dn::nn {

class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // Every parameter of this module and its children, in registration order.
  std::vector<Parameter*> parameters() const;
  int64_t parameter_count() const;

 protected:
  Parameter& register_parameter(const std::string& name, const Shape& shape);
  // Adopts `child`'s parameters under `name.`; the child object must outlive this module (own it as a member).
  void register_module(const std::string& name, Module& child);

 private:
  std::vector<std::unique_ptr<Parameter>> own_;
  std::vector<Parameter*> all_;
};

// U(-bound, bound) in row-major order from `rng`.
void uniform_fill(Tensor& t, float bound, Rng& rng);

class Linear : public Module {
 public:
  Linear(int64_t in, int64_t out, Rng& rng, bool bias = true);
  Var operator()(Var x, Activation act = Activation::none) const;
  Parameter& weight;
  Parameter* bias;
};

class Conv2d : public Module {
 public:
  Conv2d(int64_t in_channels, int64_t out_channels, int64_t kernel, int stride, Rng& rng);
  Var operator()(Var x, Activation act = Activation::none, float input_scale = 1.0f) const;  // see nn::conv2d
  Parameter& weight;  // [out, in, k, k]
  Parameter& bias;
  int stride;
};

class ConvTranspose2d : public Module {
 public:
  ConvTranspose2d(int64_t in_channels, int64_t out_channels, int64_t kernel, int stride, Rng& rng);
  Var operator()(Var x, Activation act = Activation::none) const;
  Parameter& weight;  // [in, out, k, k]
  Parameter& bias;
  int stride;
};

class GRUCell : public Module {
 public:
  GRUCell(int64_t input, int64_t hidden, Rng& rng);
  Var operator()(Var x, Var h) const;
  Parameter& weight_ih;  // [3H, I], gates r, z, n
  Parameter& weight_hh;  // [3H, H]
  Parameter& bias_ih;
  Parameter& bias_hh;
};

// LayerNorm over axis 1 (the channels of [N, C, H, W], the features of [N, C]) at every other position,
// with a learned gain (init 1) and bias (init 0) per channel: DreamerV3's normalisation of its conv nets.
class ChannelNorm : public Module {
 public:
  explicit ChannelNorm(int64_t channels, float eps = 1e-3f);
  Var operator()(Var x) const;
  Parameter& weight;  // [C]
  Parameter& bias;    // [C]
  float eps;
};

// BatchNorm in training mode over the rows of [N, C]: (x - mean) / sqrt(var + eps) gamma + beta with the
// batch's mean and (biased) variance per column; gamma init 1, beta 0; no running statistics (every
// user normalises its training batches only). PI-SAC's heads take eps 1e-3 (Keras), torch's is 1e-5.
class BatchNormTrain : public Module {
 public:
  explicit BatchNormTrain(int64_t features, float eps = 1e-3f);
  Var operator()(Var x) const;

 private:
  Parameter &gamma_, &beta_;
  float eps_;
};

enum class MlpActivation { elu, relu, tanh };

// Linear layers with an activation between them (none after the last), named like torch.nn.Sequential
// ("0", "2", "4", ...), so state dicts of the reference code map one to one.
class MLP : public Module {
 public:
  MLP(int64_t in, const std::vector<int64_t>& hidden, int64_t out, Rng& rng, MlpActivation act = MlpActivation::elu);
  Var operator()(Var x) const;
  const std::vector<std::unique_ptr<Linear>>& layers() const { return layers_; }

 private:
  std::vector<std::unique_ptr<Linear>> layers_;
  MlpActivation act_;
};

}  // namespace dn::nn
