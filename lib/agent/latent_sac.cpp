#include "agent/latent_sac.h"

#include "core/error.h"

namespace dn::agent {

LatentSac::LatentSac(const model::WorldModelFamily& world_model, const SacConfig& config, Rng& init)
    : world_model_(&world_model), sac_(world_model.signal_size(), world_model.action_dim(), config, init) {}

LatentSac::LatentSac(int64_t state_size, int64_t action_dim, const SacConfig& config, Rng& init)
    : world_model_(nullptr), sac_(state_size, action_dim, config, init) {}

model::Metrics LatentSac::update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) {
  const int64_t T = batch.time, B = batch.batch, F = sac_.feature_size(), A = sac_.action_dim();
  if (T < 2) fail(DN_EINVAL, "latent SAC needs chunks of at least 2 steps (train.chunk_length)");
  const int64_t n = (T - 1) * B;
  // Time-major rows: the states are rows 0 .. n-1, the next states rows B .. B+n-1, and row t + 1 of the
  // actions (a_t, the action between them) starts at B. The reward is r(signal_{t+1}), no gradient.
  const float* next = batch.signal + B * F;
  tape.clear();
  if (world_model_) {
    const nn::Var r = world_model_->reward(tape.constant(nn::Shape{n, F}, std::vector<float>(next, next + n * F)));
    rewards_.assign(r.data(), r.data() + n);
  } else {
    if (!batch.rewards) fail(DN_EINVAL, "state SAC needs the batch's env rewards");
    rewards_.assign(batch.rewards + B, batch.rewards + B + n);  // r_{t+1}: rows 1 .. T-1
  }
  // The phase of the update intervals: the Q optimiser steps once per update, and a checkpoint restores it.
  sac_.set_steps(sac_.q_optimizer().steps());
  const Transitions transitions{n, batch.signal, batch.actions + B * A, rewards_.data(), next, nullptr};
  const SacTerms t = sac_.update(tape, transitions, rng);
  double reward_sum = 0;
  for (float v : rewards_) reward_sum += v;
  return {{"policy/q_loss", t.q_loss},
          {"policy/actor_loss", t.actor_loss},
          {"policy/alpha_loss", t.alpha_loss},
          {"policy/alpha", t.alpha},
          {"policy/q_mean", t.q_mean},
          {"policy/target_mean", t.target_mean},
          {"policy/log_prob", t.log_prob},
          {"policy/reward", reward_sum / static_cast<double>(n)},
          {"grad_norm/actor", t.actor_grad_norm},
          {"grad_norm/q", t.q_grad_norm}};
}

}  // namespace dn::agent
