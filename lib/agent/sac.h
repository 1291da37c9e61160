// Soft Actor-Critic (Haarnoja et al. 2018, automatic temperature) on caller-owned transitions: the core
// of the latent SAC of the official Denoised MDP code (algorithm.md §4b, baselines.md §1.1-1.2) and of
// the state-space SAC baseline (pytorch_sac, baselines.md §2.2-2.3). The config switches select either
// reference's losses, actor and initialisation; everything else is shared.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/rng.h"
#include "model/latent.h"
#include "nn/adam.h"
#include "nn/modules.h"

namespace dn::agent {

struct SacConfig {
  // Each Q net: [features, action] -> q_layers x hidden -> 1. The actor: features -> actor_layers x
  // actor_hidden -> 2A (pre-tanh mean and raw std).
  int64_t hidden = 400, q_layers = 3;
  int64_t actor_hidden = 400, actor_layers = 4;
  nn::MlpActivation activation = nn::MlpActivation::elu;  // Q nets and actor (latent SAC: ELU; state SAC: ReLU)

  enum class ActorKind {
    // The world model's actor: mean = s tanh(m / s), std = softplus(raw + log(e^init_std - 1)) + min_std.
    tanh_normal_scaled,
    // pytorch_sac's: mean = m, log std = lo + (hi - lo)(tanh(raw) + 1) / 2, std = exp(log std).
    tanh_normal_clipped_log_std,
  };
  ActorKind actor_kind = ActorKind::tanh_normal_scaled;
  double mean_scale = 5.0, init_std = 5.0, min_std = 1e-4;  // scaled kind
  double log_std_min = -5.0, log_std_max = 2.0;             // clipped kind

  double actor_lr = 3e-4, q_lr = 3e-4, alpha_lr = 3e-4, adam_eps = 1e-7;
  // Global-norm clipping of each optimiser's gradients; 0 = none (the walker runs use 100 on all three).
  double actor_grad_clip = 0, q_grad_clip = 0, alpha_grad_clip = 0;
  double discount = 0.99, tau = 0.005;
  // Update k (0-based, k = steps() before the call) runs the actor and alpha steps when
  // k % actor_update_interval == 0 and the Polyak step when k % target_update_interval == 0, as
  // pytorch_sac's `step % frequency` (its first update is at an even step); the Q step runs every update.
  int64_t target_update_interval = 1, actor_update_interval = 1;
  double init_alpha = 1.0;                                            // log alpha starts at log(init_alpha)
  double target_entropy = std::numeric_limits<double>::quiet_NaN();  // NaN: -action_dim

  // true: the official Denoised MDP code's quirk, the target's entropy term is log pi(a~ | s') of the
  // CURRENT-state sample a~ under the next-state distribution; false: textbook log pi(a' | s') of the
  // a' sampled at s'. Either way the target's Q values are taken at a'. All log-probs here are taken at
  // the pre-tanh sample u; the official code recovers u as atanh(clamp(tanh u, +-0.99999997)), which
  // differs only where float tanh saturates (|u| > about 8.7, not rare at init_std 5).
  bool official_target_logprob = true;
  // true: 0.5 * MSE per Q net (the official latent SAC); false: the sum of the MSEs (pytorch_sac).
  bool q_loss_half = true;
  // true: -mean(log_alpha * sg(log pi + H)) (official latent SAC); false: mean(alpha * sg(-log pi - H))
  // (pytorch_sac). Both move alpha up while the policy's entropy -log pi is below the target H.
  bool alpha_loss_uses_log_alpha = true;

  enum class Init {
    torch_default,  // PyTorch's Linear default (kaiming-uniform weights and bias), as the official code
    orthogonal,     // orthogonal Linear weights (torch.nn.init.orthogonal_, gain 1) and zero bias: pytorch_sac
  };
  Init init = Init::torch_default;
};

// A batch of transitions in the caller's memory, row-major, `count` rows; read only during update().
struct Transitions {
  int64_t count = 0;
  const float* obs = nullptr;          // [count, feature]
  const float* action = nullptr;       // [count, A], in [-1, 1]
  const float* reward = nullptr;       // [count]
  const float* next_obs = nullptr;     // [count, feature]
  const float* nonterminal = nullptr;  // [count] (0 where s' is terminal), or nullptr: all 1
};

// What one update measured. Losses are those optimised (0 for a step the intervals skipped).
struct SacTerms {
  double q_loss = 0;       // both Q nets' losses, summed as optimised (halves when q_loss_half)
  double actor_loss = 0;   // mean(alpha log pi(a~|s) - min Q(s, a~)) through the just-updated Q nets
  double alpha_loss = 0;
  double alpha = 0;        // exp(log alpha) used by this update (read before its alpha step)
  double q_mean = 0;       // mean of Q1(s, a) and Q2(s, a) before the Q step
  double target_mean = 0;  // mean target y
  double log_prob = 0;     // mean log pi(a~|s) (the negated entropy estimate)
  double actor_grad_norm = 0, q_grad_norm = 0;  // before clipping

  SacTerms& operator+=(const SacTerms& o);  // sums (a training round's totals; divide for means)
};

// The actor: a tanh-Normal over actions, a = tanh(u), u ~ N(mean, std), both kinds of SacConfig.
// Parameters are named like the world model's Actor ("net.0.weight", ...).
class SacPolicyHead : public nn::Module {
 public:
  SacPolicyHead(int64_t feature_size, int64_t action_dim, const SacConfig& config, Rng& init);
  // The pre-tanh Gaussian for features [N, feature]: mean and std, [N, A] each.
  model::Gaussian distribution(nn::Var features) const;
  int64_t action_dim() const { return action_dim_; }
  SacConfig::ActorKind kind() const { return kind_; }
  const nn::MLP& net() const { return *net_; }

 private:
  std::unique_ptr<nn::MLP> net_;
  int64_t action_dim_;
  SacConfig::ActorKind kind_;
  float mean_scale_, raw_init_std_, min_std_, log_std_min_, log_std_max_;
};

class Sac {
 public:
  // Draws the actor, then Q1, then Q2 from `init` (targets are exact copies and draw nothing).
  Sac(int64_t feature_size, int64_t action_dim, const SacConfig& config, Rng& init);
  ~Sac();
  Sac(const Sac&) = delete;
  Sac& operator=(const Sac&) = delete;

  // One SAC step on `batch` (clears `tape` first and last):
  //   1. a~ = tanh(u), u ~ pi(.|s) reparameterised, log pi(a~|s) with the exact tanh log-det;
  //      alpha = exp(log alpha), read once, no gradient.
  //   2. y = r + discount * nonterminal * (min(Q1', Q2')(s', a') - alpha * log p), a' ~ pi(.|s'), no
  //      gradient; log p per official_target_logprob.
  //   3. Q step (one Adam over both Q nets) on the loss of q_loss_half.
  //   4. Actor step through the just-updated Q nets (frozen: only the actor gets gradients).
  //   5. alpha step (its own Adam) on the loss of alpha_loss_uses_log_alpha, from the log pi of step 1.
  //   6. Polyak: target <- (1 - tau) target + tau online, in float as std::fma(tau, online, (1 - tau) * target).
  // `rng` supplies count x A standard normals for u (row-major, as nn::standard_normal), then count x A
  // for a', whichever official_target_logprob is. Afterwards each Parameter's grad holds the gradient of
  // its step of this update (after clipping); those of a skipped step are left as they were.
  SacTerms update(nn::Tape& tape, const Transitions& batch, Rng& rng);

  const SacPolicyHead& actor() const { return *actor_; }
  const nn::MLP& q1() const { return *q1_; }
  const nn::MLP& q2() const { return *q2_; }
  const nn::MLP& q1_target() const { return *q1_target_; }
  const nn::MLP& q2_target() const { return *q2_target_; }
  nn::Parameter& log_alpha() const { return *log_alpha_; }  // shape [] (one value), named "value"

  // For checkpoints, in this order: "actor", "q1", "q2", "q1_target", "q2_target", "log_alpha"; a
  // writer names tensors "<prefix>.<group>.<parameter name>", e.g. policy.sac.q1.0.weight and
  // policy.sac.log_alpha.value. Loading writes into the same Parameters.
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const;
  // "actor_opt", "q1_opt", "q2_opt", "alpha_opt": for Adam::export_state / import_state.
  std::vector<std::pair<std::string, nn::Adam*>> optimizers();

  // Updates done; drives the intervals. Not stored in any tensor: a checkpoint saves it as metadata
  // and restores it with set_steps (the Adams keep their own step counts in their exported state).
  int64_t steps() const { return steps_; }
  const nn::Adam& q_optimizer() const { return *q1_opt_; }  // steps once per update
  void set_steps(int64_t steps) { steps_ = steps; }
  // Data-parallel training: gradients averaged over the processes before every clip (not owned).
  void set_gradient_sync(nn::GradientSync* sync) { gradient_sync_ = sync; }

  double alpha() const;             // exp(log alpha) now
  double target_entropy() const { return target_entropy_; }  // the resolved H (config NaN: -A)
  int64_t feature_size() const { return feature_size_; }
  int64_t action_dim() const { return action_dim_; }
  const SacConfig& config() const { return config_; }

 private:
  nn::Var q_value(const nn::MLP& q, nn::Var obs, nn::Var action) const;  // [N]
  void polyak(const nn::MLP& online, const nn::MLP& target) const;

  SacConfig config_;
  int64_t feature_size_, action_dim_;
  double target_entropy_;
  std::unique_ptr<SacPolicyHead> actor_;
  std::unique_ptr<nn::MLP> q1_, q2_, q1_target_, q2_target_;
  std::unique_ptr<nn::Parameter> log_alpha_;
  std::unique_ptr<nn::Adam> actor_opt_, q1_opt_, q2_opt_, alpha_opt_;
  std::vector<nn::Parameter*> q_params_;  // of both Q nets
  int64_t steps_ = 0;
  nn::GradientSync* gradient_sync_ = nullptr;
};

// Shared with the pixel SAC learners (agent/curl.h).
// An MLP initialised as config.init asks (with orthogonal init the PyTorch-default draws come from a
// scratch stream and `init` feeds only the orthogonal matrices).
std::unique_ptr<nn::MLP> make_mlp(int64_t in, const std::vector<int64_t>& hidden, int64_t out, const SacConfig& config,
                                  Rng& init);
void copy_values(const nn::Module& from, const nn::Module& to);  // same structure: every value copied
// target <- (1 - tau) target + tau online, as std::fma(tau, online, (1 - tau) * target) per element.
void polyak_update(const nn::Module& online, const nn::Module& target, double tau);
nn::Var minimum(nn::Var a, nn::Var b);  // torch.min(a, b) (ties send the gradient to a)
// Every parameter of the modules, in order (one optimiser over several modules).
std::vector<nn::Parameter*> parameters_of(std::initializer_list<const nn::Module*> modules);
// The temperature's parameter: log(init_alpha), shape [] (one value), named "value".
std::unique_ptr<nn::Parameter> make_log_alpha(double init_alpha);
double mean_of(nn::Var x);             // in double

// Fills a [rows, cols] weight as torch.nn.init.orthogonal_ (gain 1): rows x cols standard normals in
// row-major order, QR of the taller orientation with R's diagonal made positive. Exposed for tests.
void orthogonal_fill(nn::Tensor& weight, Rng& rng);

}  // namespace dn::agent
