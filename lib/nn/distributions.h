// Diagonal Gaussians and the tanh-squashed Gaussian of the actor, built from differentiable ops.
// Functions ending in _sum reduce over the last axis (the event dimension, as Independent(., 1)).
#pragma once

#include "core/rng.h"
#include "nn/ops.h"

namespace dn::nn {

// Standard-normal noise of `shape` drawn from `rng`, in row-major order, as a constant.
Var standard_normal(Tape& tape, const Shape& shape, Rng& rng);
// Reparameterised sample mu + sigma * eps; gradients flow into mu and sigma.
Var normal_rsample(Var mu, Var sigma, Rng& rng);
// log N(x; mu, sigma) per element.
Var normal_log_prob(Var x, Var mu, Var sigma);
Var normal_log_prob_sum(Var x, Var mu, Var sigma);
// KL(N(mu_q, sigma_q) || N(mu_p, sigma_p)) summed over the last axis.
Var normal_kl_sum(Var mu_q, Var sigma_q, Var mu_p, Var sigma_p);

// tanh-Normal: a = tanh(u), u ~ N(mu, sigma). log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u)), stable for large |u|.
Var tanh_log_det_jacobian(Var u);
// log-prob of the action tanh(u) given the pre-tanh sample u, summed over the last axis.
Var tanh_normal_log_prob_sum(Var u, Var mu, Var sigma);
// log-prob of a given action a; |a| is clamped to 0.99999997 before atanh, as the reference bijector does.
Var tanh_normal_log_prob_of_action_sum(Var action, Var mu, Var sigma);

}  // namespace dn::nn
