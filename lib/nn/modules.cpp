#include "nn/modules.h"

#include <cmath>

#include "core/error.h"

namespace dn::nn {

std::vector<Parameter*> Module::parameters() const { return all_; }

int64_t Module::parameter_count() const {
  int64_t n = 0;
  for (const Parameter* p : all_) n += p->value.numel();
  return n;
}

Parameter& Module::register_parameter(const std::string& name, const Shape& shape) {
  for (const Parameter* p : all_)
    if (p->name == name) fail(DN_EINVAL, "duplicate parameter name " + name);
  own_.push_back(std::make_unique<Parameter>());
  Parameter& p = *own_.back();
  p.name = name;
  p.value = Tensor(shape);
  p.grad = Tensor(shape);
  all_.push_back(&p);
  return p;
}

void Module::register_module(const std::string& name, Module& child) {
  for (Parameter* p : child.all_) {
    p->name = name + "." + p->name;
    all_.push_back(p);
  }
}

void uniform_fill(Tensor& t, float bound, Rng& rng) {
  for (float& v : t.span()) v = static_cast<float>(rng.uniform(-bound, bound));
}

namespace {
float inv_sqrt(int64_t fan_in) { return fan_in > 0 ? 1.0f / std::sqrt(static_cast<float>(fan_in)) : 0.0f; }
}  // namespace

// kaiming_uniform(a = sqrt(5)) gives bound sqrt(6 / ((1 + 5) fan_in)) = 1 / sqrt(fan_in); the bias uses the same.
Linear::Linear(int64_t in, int64_t out, Rng& rng, bool with_bias)
    : weight(register_parameter("weight", Shape{out, in})),
      bias(with_bias ? &register_parameter("bias", Shape{out}) : nullptr) {
  uniform_fill(weight.value, inv_sqrt(in), rng);
  if (bias) uniform_fill(bias->value, inv_sqrt(in), rng);
}

Var Linear::operator()(Var x, Activation act) const {
  Tape& t = *x.tape;
  return linear(x, t.param(weight), bias ? t.param(*bias) : Var{}, act);
}

Conv2d::Conv2d(int64_t in_channels, int64_t out_channels, int64_t kernel, int stride_, Rng& rng)
    : weight(register_parameter("weight", Shape{out_channels, in_channels, kernel, kernel})),
      bias(register_parameter("bias", Shape{out_channels})),
      stride(stride_) {
  const float bound = inv_sqrt(in_channels * kernel * kernel);
  uniform_fill(weight.value, bound, rng);
  uniform_fill(bias.value, bound, rng);
}

Var Conv2d::operator()(Var x, Activation act, float input_scale) const {
  Tape& t = *x.tape;
  return conv2d(x, t.param(weight), t.param(bias), stride, act, input_scale);
}

// PyTorch takes fan_in of a transposed conv from weight dim 1: out_channels * k * k.
ConvTranspose2d::ConvTranspose2d(int64_t in_channels, int64_t out_channels, int64_t kernel, int stride_, Rng& rng)
    : weight(register_parameter("weight", Shape{in_channels, out_channels, kernel, kernel})),
      bias(register_parameter("bias", Shape{out_channels})),
      stride(stride_) {
  const float bound = inv_sqrt(out_channels * kernel * kernel);
  uniform_fill(weight.value, bound, rng);
  uniform_fill(bias.value, bound, rng);
}

Var ConvTranspose2d::operator()(Var x, Activation act) const {
  Tape& t = *x.tape;
  return conv_transpose2d(x, t.param(weight), t.param(bias), stride, act);
}

GRUCell::GRUCell(int64_t input, int64_t hidden, Rng& rng)
    : weight_ih(register_parameter("weight_ih", Shape{3 * hidden, input})),
      weight_hh(register_parameter("weight_hh", Shape{3 * hidden, hidden})),
      bias_ih(register_parameter("bias_ih", Shape{3 * hidden})),
      bias_hh(register_parameter("bias_hh", Shape{3 * hidden})) {
  const float bound = inv_sqrt(hidden);
  for (Parameter* p : parameters()) uniform_fill(p->value, bound, rng);
}

Var GRUCell::operator()(Var x, Var h) const {
  Tape& t = *x.tape;
  return gru_cell(x, h, t.param(weight_ih), t.param(weight_hh), t.param(bias_ih), t.param(bias_hh));
}

BatchNormTrain::BatchNormTrain(int64_t features, float eps)
    : gamma_(register_parameter("gamma", Shape{features})), beta_(register_parameter("beta", Shape{features})), eps_(eps) {
  gamma_.value.fill(1.0f);
}

Var BatchNormTrain::operator()(Var x) const {
  Tape& t = *x.tape;
  return batch_norm(x, t.param(gamma_), t.param(beta_), eps_);
}

ChannelNorm::ChannelNorm(int64_t channels, float eps_)
    : weight(register_parameter("weight", Shape{channels})), bias(register_parameter("bias", Shape{channels})), eps(eps_) {
  weight.value.fill(1.0f);
}

Var ChannelNorm::operator()(Var x) const {
  Tape& t = *x.tape;
  return channel_norm(x, t.param(weight), t.param(bias), eps);
}

MLP::MLP(int64_t in, const std::vector<int64_t>& hidden, int64_t out, Rng& rng, MlpActivation act) : act_(act) {
  int64_t width = in;
  for (size_t i = 0; i <= hidden.size(); ++i) {
    const int64_t next = i < hidden.size() ? hidden[i] : out;
    layers_.push_back(std::make_unique<Linear>(width, next, rng));
    register_module(std::to_string(2 * i), *layers_.back());
    width = next;
  }
}

Var MLP::operator()(Var x) const {
  // ELU and ReLU are fused into the hidden layers (one stored tensor per layer); tanh is applied apart.
  const Activation fused = act_ == MlpActivation::elu ? Activation::elu : act_ == MlpActivation::relu ? Activation::relu : Activation::none;
  for (size_t i = 0; i < layers_.size(); ++i) {
    const bool last = i + 1 == layers_.size();
    x = (*layers_[i])(x, last ? Activation::none : fused);
    if (!last && act_ == MlpActivation::tanh) x = tanh(x);
  }
  return x;
}

}  // namespace dn::nn
