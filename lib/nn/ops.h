// Differentiable ops on tape variables. Every op records one node; its backward adds into the
// gradients of those inputs that lead to an unfrozen parameter. Binary ops broadcast like NumPy.
#pragma once

#include <span>
#include <vector>

#include "nn/tape.h"

namespace dn::nn {

// Elementwise, one input.
Var relu(Var x);
Var elu(Var x, float alpha = 1.0f);
Var tanh(Var x);
Var sigmoid(Var x);
Var softplus(Var x);  // PyTorch's: log(1 + e^x), and x itself above 20
Var exp(Var x);
Var log(Var x);
Var square(Var x);
Var sqrt(Var x);
Var atanh(Var x);
Var neg(Var x);
Var clamp(Var x, float lo, float hi);  // gradient 1 where lo <= x <= hi, as torch.clamp
Var clamp_min(Var x, float lo);
Var add(Var x, float c);
Var mul(Var x, float c);

// Elementwise, two inputs with broadcasting.
Var add(Var a, Var b);
Var sub(Var a, Var b);
Var mul(Var a, Var b);
Var div(Var a, Var b);
Var maximum(Var a, Var b);  // ties send the gradient to a

inline Var operator+(Var a, Var b) { return add(a, b); }
inline Var operator-(Var a, Var b) { return sub(a, b); }
inline Var operator*(Var a, Var b) { return mul(a, b); }
inline Var operator/(Var a, Var b) { return div(a, b); }
inline Var operator-(Var a) { return neg(a); }
inline Var operator+(Var a, float c) { return add(a, c); }
inline Var operator-(Var a, float c) { return add(a, -c); }
inline Var operator*(Var a, float c) { return mul(a, c); }
inline Var operator*(float c, Var a) { return mul(a, c); }

// Reductions. sum/mean of everything give shape [] (one element).
Var sum(Var x);
Var mean(Var x);
Var sum(Var x, int axis, bool keepdim = false);
Var mean(Var x, int axis, bool keepdim = false);
// sum((a - b)^2) over all elements of two tensors of one shape, as sum(square(a - b)) gives it bit for bit
// but without storing the difference or its square (the image loss: two fewer frame-sized tensors).
Var squared_distance(Var a, Var b);

// Shapes. reshape shares the values; slice/concat/stack copy.
Var reshape(Var x, const Shape& shape);
Var slice(Var x, int axis, int64_t start, int64_t length);
Var select(Var x, int axis, int64_t index);  // slice of length 1 with the axis removed
Var concat(std::span<const Var> xs, int axis);
Var concat(std::initializer_list<Var> xs, int axis);
Var stack(std::span<const Var> xs, int axis = 0);
std::vector<Var> split(Var x, int axis, std::span<const int64_t> sizes);
std::vector<Var> chunk(Var x, int pieces, int axis);

// Activations fused into linear and the convolutions: only the activated output is stored, and the
// backward takes the derivative from it (ELU with alpha 1: y + 1 below 0), as PyTorch keeps one tensor
// per layer where we would otherwise keep two. The convolutions take none or relu.
enum class Activation { none, relu, elu };

// Dense algebra. matmul: [M, K] x [K, N]. linear: x [..., in], w [out, in], optional b [out] (pass Var{}),
// then `act`.
Var matmul(Var a, Var b);
Var linear(Var x, Var w, Var b, Activation act = Activation::none);

// x [N, C, H, W], w [O, C, kh, kw], b [O] or Var{}: VALID padding, output (H - kh) / stride + 1. The input is
// read as x * input_scale (pixels / 255 without storing the scaled frames; the same float products, so
// the same output as conv2d(x * input_scale, ...)).
Var conv2d(Var x, Var w, Var b, int stride, Activation act = Activation::none, float input_scale = 1.0f);
// x [N, Cin, H, W], w [Cin, Cout, kh, kw] (PyTorch layout), b [Cout] or Var{}: padding 0, output_padding 0,
// output (H - 1) * stride + kh.
Var conv_transpose2d(Var x, Var w, Var b, int stride, Activation act = Activation::none);

// LayerNorm over axis 1 of x [N, C, ...] at every other position (biased variance, eps inside the root),
// then gain [C] and bias [C]: torch.nn.functional.layer_norm over channels, as DreamerV3's ChLayerNorm.
Var channel_norm(Var x, Var gain, Var bias, float eps = 1e-3f);

// Filter response normalisation with a thresholded linear unit (Singh & Krishnan 2020), per plane of
// x [N, C, H, W]: max(gamma x / sqrt(mean_{H,W} x^2 + eps) + beta, tau), gamma, beta, tau [C]. One node that
// stores its output and one float per plane (it reads x, which its producer stores, in the backward).
Var filter_response_norm(Var x, Var gamma, Var beta, Var tau, float eps = 1e-6f);

// BatchNorm in training mode over the rows of x [N, C]: (x - mean) / sqrt(var + eps) gamma + beta with the
// batch's mean and biased variance per column; one node.
Var batch_norm(Var x, Var gamma, Var beta, float eps = 1e-3f);

// torch.nn.GRUCell: x [N, I], h [N, H], w_ih [3H, I], w_hh [3H, H], b_ih, b_hh [3H]; gates in order r, z, n,
// with the reset gate applied after the hidden matmul: n = tanh(W_in x + b_in + r * (W_hn h + b_hn)).
Var gru_cell(Var x, Var h, Var w_ih, Var w_hh, Var b_ih, Var b_hh);

}  // namespace dn::nn
