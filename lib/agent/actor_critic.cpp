#include "agent/actor_critic.h"

#include <cmath>
#include <limits>

#include "nn/distributions.h"

namespace dn::agent {

using nn::Var;

namespace {
std::vector<int64_t> repeat(int64_t width, int64_t layers) { return std::vector<int64_t>(static_cast<size_t>(layers), width); }
}  // namespace

Actor::Actor(int64_t feature_size, int64_t action_dim, const PolicyConfig& c, Rng& init)
    : net_(std::make_unique<nn::MLP>(feature_size, repeat(c.hidden, c.actor_layers), 2 * action_dim, init)),
      action_dim_(action_dim),
      mean_scale_(static_cast<float>(c.mean_scale)),
      raw_init_std_(static_cast<float>(std::log(std::expm1(c.init_std)))),
      min_std_(static_cast<float>(c.min_std)) {
  register_module("net", *net_);
}

model::Gaussian Actor::distribution(Var x_features) const {
  const auto halves = nn::chunk((*net_)(x_features), 2, 1);
  const Var mean = nn::tanh(halves[0] * (1.0f / mean_scale_)) * mean_scale_;
  const Var std = nn::softplus(halves[1] + raw_init_std_) + min_std_;
  return {mean, std};
}

namespace {
// log N(u; m, s) - log|d tanh(u)/du|, summed over dims (constants dropped: only comparisons use it).
double tanh_normal_log_prob(const double* u, const float* mean, const float* std, int64_t n) {
  double lp = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double z = (u[i] - mean[i]) / std[i];
    const double log_det = 2.0 * (std::log(2.0) - u[i] - std::log1p(std::exp(-2.0 * u[i])));
    lp += -0.5 * z * z - std::log(static_cast<double>(std[i])) - log_det;
  }
  return lp;
}
}  // namespace

void tanh_normal_sample_mode(const float* mean, const float* std, int64_t action_dim, int samples, Rng& rng, float* action) {
  std::vector<double> u(static_cast<size_t>(action_dim)), best(static_cast<size_t>(action_dim));
  double best_lp = -std::numeric_limits<double>::infinity();
  for (int s = 0; s < samples; ++s) {
    for (int64_t i = 0; i < action_dim; ++i) u[i] = mean[i] + std[i] * rng.normal();
    const double lp = tanh_normal_log_prob(u.data(), mean, std, action_dim);
    if (lp > best_lp) {
      best_lp = lp;
      best = u;
    }
  }
  for (int64_t i = 0; i < action_dim; ++i) action[i] = static_cast<float>(std::tanh(best[i]));
}

void tanh_normal_sample(const float* mean, const float* std, int64_t action_dim, Rng& rng, float* action) {
  for (int64_t i = 0; i < action_dim; ++i) action[i] = static_cast<float>(std::tanh(mean[i] + std[i] * rng.normal()));
}

Var lambda_returns(Var rewards, Var values, double discount, double lambda) {
  const int64_t H = rewards.shape()[0];
  const float g = static_cast<float>(discount), l = static_cast<float>(lambda);
  std::vector<Var> returns(static_cast<size_t>(H - 1));
  Var next = nn::select(values, 0, H - 1);  // R_{H-1} = V_{H-1}
  for (int64_t k = H - 2; k >= 0; --k) {
    const Var v_next = nn::select(values, 0, k + 1);
    const Var target = k == H - 2 ? v_next : v_next * (1.0f - l) + next * l;
    next = nn::select(rewards, 0, k) + target * g;
    returns[static_cast<size_t>(k)] = next;
  }
  return nn::stack(returns, 0);
}

DynamicsBackprop::DynamicsBackprop(const model::WorldModelFamily& world_model, const PolicyConfig& c, Rng& init)
    : world_model_(world_model), config_(c) {
  const int64_t xf = world_model.signal_size();
  actor_ = std::make_unique<Actor>(xf, world_model.action_dim(), c, init);
  value_ = std::make_unique<nn::MLP>(xf, repeat(c.hidden, c.value_layers), 1, init);
  actor_opt_ = std::make_unique<nn::Adam>(actor_->parameters(), nn::AdamOptions{.lr = c.actor_lr, .eps = c.adam_eps});
  value_opt_ = std::make_unique<nn::Adam>(value_->parameters(), nn::AdamOptions{.lr = c.value_lr, .eps = c.adam_eps});
}

PolicyTerms DynamicsBackprop::update(nn::Tape& tape, const float* start_features, int64_t count, Rng& rng) {
  const int64_t H = config_.horizon, F = world_model_.signal_size();
  tape.clear();
  Var signal = tape.constant(nn::Shape{count, F}, std::vector<float>(start_features, start_features + count * F));

  PolicyTerms terms;
  Var returns, weights, features;
  {
    // Frozen for the actor's backward: the x transition, r_x and the value (gradients still pass through).
    std::vector<nn::Parameter*> frozen = world_model_.imagination_parameters();
    for (nn::Parameter* p : value_->parameters()) frozen.push_back(p);
    nn::FreezeGuard freeze(frozen);

    std::vector<Var> imagined, entropies;
    const bool entropy_bonus = config_.actor_entropy > 0;
    double std_sum = 0, abs_sum = 0;
    for (int64_t k = 0; k < H; ++k) {
      const model::Gaussian d = actor_->distribution(tape.detach(signal));  // the input is stop-gradient
      const Var u = nn::normal_rsample(d.mean, d.std, rng);
      const Var action = nn::tanh(u);
      // The action that leads to s_{k+1} is weighted with R_k (k < H - 1), as DreamerV2 aligns them.
      if (entropy_bonus && k < H - 1) entropies.push_back(-nn::tanh_normal_log_prob_sum(u, d.mean, d.std));
      for (int64_t i = 0; i < action.numel(); ++i) {
        std_sum += d.std.data()[i];
        abs_sum += std::fabs(action.data()[i]);
      }
      signal = world_model_.imagine_step(signal, action, rng);
      imagined.push_back(signal);
    }
    features = nn::concat(imagined, 0);  // [H * N, xf], time-major
    const Var rewards = nn::reshape(world_model_.reward(features), nn::Shape{H, count});
    const Var values = nn::reshape((*value_)(features), nn::Shape{H, count});
    returns = lambda_returns(rewards, values, config_.discount, config_.lambda);  // [H-1, N]
    std::vector<float> w(static_cast<size_t>(H - 1));
    for (int64_t k = 0; k < H - 1; ++k) w[static_cast<size_t>(k)] = static_cast<float>(std::pow(config_.discount, k));
    weights = tape.constant(nn::Shape{H - 1, 1}, w);
    Var objective = returns;
    if (entropy_bonus) {
      const Var entropy = nn::stack(entropies, 0);  // [H-1, N]
      terms.entropy = nn::mean(entropy).item();
      objective = returns + entropy * static_cast<float>(config_.actor_entropy);
    }
    const Var actor_loss = -nn::mean(weights * objective);
    actor_opt_->zero_grad();
    tape.backward(actor_loss);
    terms.actor_grad_norm = nn::clip_grad_norm(actor_->parameters(), config_.grad_clip, gradient_sync_);
    actor_opt_->step();
    terms.actor_loss = actor_loss.item();
    terms.imagined_reward = nn::mean(rewards).item();
    terms.imagined_value = nn::mean(values).item();
    const double n = static_cast<double>(H) * count * actor_->action_dim();
    terms.actor_std = std_sum / n;
    terms.action_abs = abs_sum / n;
  }
  // Value regression onto the (detached) lambda-returns, on detached imagined states. Only those two
  // arrays outlive the actor's graph: the tape restarts from copies of them, so the imagination's
  // activations are freed before the value's forward (PyTorch frees its graph after backward as well).
  auto copy_of = [](Var x) { return nn::Tensor(x.shape(), std::vector<float>(x.data(), x.data() + x.numel())); };
  const nn::Tensor feature_copy = copy_of(features), return_copy = copy_of(returns), weight_copy = copy_of(weights);
  tape.clear();
  const Var v = nn::slice(nn::reshape((*value_)(tape.constant(feature_copy)), nn::Shape{H, count}), 0, 0, H - 1);
  const Var value_loss = nn::mean(tape.constant(weight_copy) * nn::square(v - tape.constant(return_copy))) * 0.5f;
  value_opt_->zero_grad();
  tape.backward(value_loss);
  terms.value_grad_norm = nn::clip_grad_norm(value_->parameters(), config_.grad_clip, gradient_sync_);
  value_opt_->step();
  terms.value_loss = value_loss.item();
  return terms;
}

model::Metrics DynamicsBackprop::update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) {
  const PolicyTerms t = update(tape, batch.signal, batch.time * batch.batch, rng);
  model::Metrics m{{"policy/actor_loss", t.actor_loss},        {"policy/value_loss", t.value_loss},
                   {"policy/imagined_reward", t.imagined_reward}, {"policy/imagined_value", t.imagined_value},
                   {"policy/actor_std", t.actor_std},          {"policy/action_abs", t.action_abs},
                   {"grad_norm/actor", t.actor_grad_norm},     {"grad_norm/value", t.value_grad_norm}};
  if (config_.actor_entropy > 0) m.push_back({"policy/entropy", t.entropy});
  return m;
}

}  // namespace dn::agent
