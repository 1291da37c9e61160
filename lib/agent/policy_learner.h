// The policy-learner interface (architecture.md, "Learner components"): a learner trains a tanh-Normal
// actor on a world-model family's signal features and acts from them. Learners: backprop (dynamics
// backpropagation, agent/actor_critic.h) and sac (latent SAC, agent/latent_sac.h). A new learner is new
// files here and one entry in make_policy_learner (agent/policy_learner.cpp).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/rng.h"
#include "model/family.h"
#include "nn/adam.h"

namespace dn::agent {

// The posterior of one trained batch, as the world-model step left it (or, without a world model, the
// env states of the sampled chunks).
struct PolicyBatch {
  int64_t time = 0, batch = 0;
  const float* signal = nullptr;   // [T * B, signal size], time-major, detached
  const float* actions = nullptr;  // [T, B, A], row t = a_{t-1} (the batch's actions)
  const float* rewards = nullptr;  // [T, B], row t = r_t, the env's reward on arriving at step t
  // Pixel learners without a world model (curl): frame stacks [T, B, 3 x frames, S, S] uint8 of the
  // chunks (T = 2: one transition each; agent/frame_stack.h), in place of signal.
  const uint8_t* pixels = nullptr;
};

class PolicyLearner {
 public:
  virtual ~PolicyLearner() = default;

  virtual const char* kind() const = 0;  // the config's policy.kind
  virtual int64_t action_dim() const = 0;
  // One update from a trained batch's posterior; named metrics ("policy/actor_loss", "grad_norm/actor",
  // ...; the trainer logs them under train/ averaged over a round). The tape is cleared first.
  virtual model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) = 0;
  // The actor's pre-tanh Gaussian at signal features [N, signal size] (actions are tanh of its samples).
  // Only reads the learner: threads may call it concurrently with their own tapes.
  virtual model::Gaussian action_distribution(nn::Var signal) const = 0;

  // Learners with an observation encoder of their own (the pixel SAC baselines): the size and the features
  // of observations [N, observation size] (what `denoise probe` reads of them). Others have none: 0, and
  // DN_EINVAL.
  virtual int64_t observation_feature_size() const { return 0; }
  virtual nn::Var observation_features(nn::Var observation) const;
  // The parameters observation_features reads (what fine-tuning that representation trains); none by default.
  virtual std::vector<nn::Parameter*> observation_feature_parameters() const { return {}; }

  // Checkpoints: parameters in named groups ("actor", "value", ...) and optimisers by name.
  virtual std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> parameter_groups() const = 0;
  virtual std::vector<std::pair<std::string, nn::Adam*>> optimizers() = 0;
  std::vector<std::pair<std::string, const nn::Adam*>> optimizers() const;

  // Data-parallel training (lib/dist): every optimiser step first averages its gradients over the
  // processes through `sync` (not owned; null, the default: one process).
  virtual void set_gradient_sync(nn::GradientSync* sync) { gradient_sync_ = sync; }

 protected:
  nn::GradientSync* gradient_sync_ = nullptr;
};

struct PolicyConfig;

// The learner that config.kind names ("backprop", "sac") on `family`'s signal; family may be null (no
// world model: the signal is the env's state of state_size values, which only sac learns from, with the
// env's rewards). Throws DN_EINVAL for an unknown kind or a learner that needs a world model.
std::unique_ptr<PolicyLearner> make_policy_learner(const PolicyConfig& config, const model::WorldModelFamily* family,
                                                   int64_t state_size, int64_t action_dim, Rng& init);

}  // namespace dn::agent
