// Policy learning by backpropagation through the learned x dynamics (Dreamer-style; algorithm.md §4a):
// a tanh-Normal actor and a value net on the x feature, trained on 15-step imagined rollouts from every
// posterior state with lambda-returns. The transition, reward and value parameters are frozen during
// the actor's backward, so the actor gradient flows action -> GRU -> next state -> reward/value.
#pragma once

#include <memory>
#include <vector>

#include <string>

#include "agent/policy_learner.h"
#include "agent/curl.h"
#include "agent/dbc.h"
#include "agent/pisac.h"
#include "agent/sac.h"
#include "core/rng.h"
#include "model/family.h"
#include "nn/adam.h"
#include "nn/modules.h"

namespace dn::agent {

// The policy section of the config (policy.*): the learner's kind and each learner's settings.
struct PolicyConfig {
  std::string kind = "backprop";  // backprop | sac
  int64_t horizon = 15;
  double discount = 0.99, lambda = 0.95;
  double actor_lr = 8e-5, value_lr = 8e-5, grad_clip = 100.0, adam_eps = 1e-7;
  int64_t hidden = 400, actor_layers = 4, value_layers = 3;
  double mean_scale = 5.0, init_std = 5.0, min_std = 1e-4;
  // Weight eta of an entropy bonus on the imagined actions (0: none, as Dreamer V1 and the paper). The
  // actor loss becomes -mean(w (R - eta log pi(a))), DreamerV2's form, with -log pi(a) estimated from
  // the reparameterised sample. At the tanh bounds the return's gradient vanishes (1 - a^2 -> 0) while
  // this one does not, so it keeps a saturated actor able to move.
  double actor_entropy = 0.0;
  // policy.kind = sac: latent SAC's settings (the actor's sizes and std above are shared with it).
  SacConfig sac;
  PixelSacConfig pixel;  // the core of the pixel learners below (copied into each)
  CurlConfig curl;       // policy.kind = curl
  DbcConfig dbc;         // policy.kind = dbc
  PisacConfig pisac;     // policy.kind = pisac
};

// The actor's tanh-Normal: a = tanh(u), u ~ N(mean, std) with mean = s tanh(m / s) and
// std = softplus(raw + log(e^init_std - 1)) + min_std.
class Actor : public nn::Module {
 public:
  Actor(int64_t feature_size, int64_t action_dim, const PolicyConfig& config, Rng& init);
  model::Gaussian distribution(nn::Var x_features) const;  // pre-tanh Gaussian, [N, A] each
  int64_t action_dim() const { return action_dim_; }

 private:
  std::unique_ptr<nn::MLP> net_;
  int64_t action_dim_;
  float mean_scale_, raw_init_std_, min_std_;
};

// "Mode" of the tanh-Normal as the reference SampleDist does: the best of `samples` reparameterised
// samples by log-prob (so still stochastic). mean/std: one row of A values each; writes A actions.
void tanh_normal_sample_mode(const float* mean, const float* std, int64_t action_dim, int samples, Rng& rng, float* action);
// One tanh-Normal sample (exploration): a = tanh(mean + std * eps).
void tanh_normal_sample(const float* mean, const float* std, int64_t action_dim, Rng& rng, float* action);

struct PolicyTerms {
  double actor_loss = 0, value_loss = 0, imagined_reward = 0, imagined_value = 0, actor_grad_norm = 0, value_grad_norm = 0;
  double actor_std = 0;   // mean pre-tanh std over imagined steps (a collapse to min_std shows here)
  double action_abs = 0;  // mean |a| over imagined steps (near 1: saturated, bang-bang actions)
  double entropy = 0;     // mean estimate -log pi(a) over the weighted steps (only when actor_entropy > 0)

  PolicyTerms& operator+=(const PolicyTerms& o) {  // sums over a training round's updates
    actor_loss += o.actor_loss, value_loss += o.value_loss, imagined_reward += o.imagined_reward;
    imagined_value += o.imagined_value, actor_grad_norm += o.actor_grad_norm, value_grad_norm += o.value_grad_norm;
    actor_std += o.actor_std, action_abs += o.action_abs, entropy += o.entropy;
    return *this;
  }
};

// policy.kind = backprop.
class DynamicsBackprop final : public PolicyLearner {
 public:
  DynamicsBackprop(const model::WorldModelFamily& world_model, const PolicyConfig& config, Rng& init);

  // One actor and value update from start states [N, signal] (detached posterior signal features).
  PolicyTerms update(nn::Tape& tape, const float* start_features, int64_t count, Rng& rng);

  // PolicyLearner: every posterior state of the batch starts an imagined rollout.
  const char* kind() const override { return "backprop"; }
  int64_t action_dim() const override { return actor_->action_dim(); }
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;
  model::Gaussian action_distribution(nn::Var signal) const override { return actor_->distribution(signal); }
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const override {
    return {{"actor", actor_->parameters()}, {"value", value_->parameters()}};
  }
  std::vector<std::pair<std::string, nn::Adam*>> optimizers() override {
    return {{"actor_adam", actor_opt_.get()}, {"value_adam", value_opt_.get()}};
  }

  const Actor& actor() const { return *actor_; }
  const nn::MLP& value_net() const { return *value_; }
  nn::Adam& actor_optimizer() { return *actor_opt_; }
  nn::Adam& value_optimizer() { return *value_opt_; }
  const nn::Adam& actor_optimizer() const { return *actor_opt_; }
  const nn::Adam& value_optimizer() const { return *value_opt_; }
  const PolicyConfig& config() const { return config_; }

 private:
  const model::WorldModelFamily& world_model_;
  PolicyConfig config_;
  std::unique_ptr<Actor> actor_;
  std::unique_ptr<nn::MLP> value_;
  std::unique_ptr<nn::Adam> actor_opt_, value_opt_;
};

// Lambda-returns over a horizon of H values (r, v: [H, N]) as the reference lambda_return: returns
// [H - 1, N] with R_{H-2} = r_{H-2} + g v_{H-1} and R_k = r_k + g ((1 - l) v_{k+1} + l R_{k+1}).
nn::Var lambda_returns(nn::Var rewards, nn::Var values, double discount, double lambda);

}  // namespace dn::agent
