#include "nn/distributions.h"

#include <cmath>
#include <numbers>
#include <string>

#include "core/error.h"

namespace dn::nn {

namespace {
const float kHalfLog2Pi = static_cast<float>(0.5 * std::log(2.0 * std::numbers::pi));
const float kLog2 = static_cast<float>(std::numbers::ln2);
}  // namespace

Var standard_normal(Tape& tape, const Shape& shape, Rng& rng) {
  const Var eps = tape.full(shape, 0.0f);
  float* v = tape.node(eps.id).value;
  const Rng::BatchShard& shard = rng.batch_shard();
  if (shard.rows == 0) {
    for (int64_t i = 0; i < shape.numel(); ++i) v[i] = static_cast<float>(rng.normal());
    return eps;
  }
  // A sharded batch: draw every global row of each local batch in order, keep this process's.
  const int64_t rows = shape.rank() == 0 ? 1 : shape[0];
  if (rows % shard.count != 0)
    fail(DN_ESTATE, "a sharded noise draw of " + std::to_string(rows) + " rows is not whole batches of " +
                        std::to_string(shard.count));
  const int64_t width = rows == 0 ? 0 : shape.numel() / rows;
  const int64_t before = shard.begin * width, after = (shard.rows - shard.begin - shard.count) * width;
  for (int64_t b = 0; b < rows / shard.count; ++b) {
    for (int64_t i = 0; i < before; ++i) rng.normal();
    for (int64_t i = 0; i < shard.count * width; ++i) *v++ = static_cast<float>(rng.normal());
    for (int64_t i = 0; i < after; ++i) rng.normal();
  }
  return eps;
}

Var normal_rsample(Var mu, Var sigma, Rng& rng) {
  return mu + sigma * standard_normal(*mu.tape, mu.shape(), rng);
}

Var normal_log_prob(Var x, Var mu, Var sigma) {
  const Var z = (x - mu) / sigma;
  return -(square(z) * 0.5f + log(sigma)) - kHalfLog2Pi;
}

Var normal_log_prob_sum(Var x, Var mu, Var sigma) { return sum(normal_log_prob(x, mu, sigma), -1); }

Var normal_kl_sum(Var mu_q, Var sigma_q, Var mu_p, Var sigma_p) {
  const Var var_ratio = square(sigma_q / sigma_p);
  const Var mean_term = square((mu_q - mu_p) / sigma_p);
  return sum((var_ratio + mean_term - 1.0f - log(var_ratio)) * 0.5f, -1);
}

Var tanh_log_det_jacobian(Var u) { return (neg(u) - softplus(u * -2.0f) + kLog2) * 2.0f; }

Var tanh_normal_log_prob_sum(Var u, Var mu, Var sigma) {
  return sum(normal_log_prob(u, mu, sigma) - tanh_log_det_jacobian(u), -1);
}

Var tanh_normal_log_prob_of_action_sum(Var action, Var mu, Var sigma) {
  const float bound = 0.99999997f;
  return tanh_normal_log_prob_sum(atanh(clamp(action, -bound, bound)), mu, sigma);
}

}  // namespace dn::nn
