#include "agent/acting.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "agent/actor_critic.h"
#include "agent/frame_stack.h"
#include "core/error.h"
#include "nn/gemm.h"

namespace dn::agent {

void ActingState::reset(const model::WorldModelFamily& model, model::FilterScope scope) {
  filter = model.start_episode(scope);
  action.assign(static_cast<size_t>(model.action_dim()), 0.0f);
  features.assign(static_cast<size_t>(model.feature_size()), 0.0f);
}

void ActingState::reset(int64_t action_dim) {
  filter.reset();
  action.assign(static_cast<size_t>(action_dim), 0.0f);
  features.clear();
}

void choose_action(const float* mean, const float* std, int64_t A, ActionMode mode, double exploration_noise, Rng& rng,
                   float* action) {
  if (mode == ActionMode::Mean)
    for (int64_t i = 0; i < A; ++i) action[i] = std::tanh(mean[i]);
  else if (mode == ActionMode::Mode)
    tanh_normal_sample_mode(mean, std, A, 100, rng, action);
  else
    tanh_normal_sample(mean, std, A, rng, action);
  if (mode == ActionMode::Explore)
    for (int64_t i = 0; i < A; ++i)
      action[i] = static_cast<float>(std::clamp(action[i] + exploration_noise * rng.normal(), -1.0, 1.0));
}

void act(const model::WorldModelFamily& model, const PolicyLearner& policy, ActingState& state, const uint8_t* frame,
         ActionMode mode, double exploration_noise, nn::Tape& tape, Rng& rng, float* action) {
  const nn::ProductSignalHold hold;  // once for the step's products, not once per product (nn/gemm.h)
  model.filter(*state.filter, frame, state.action.data(), 1, false, tape, rng, state.features.data());
  const nn::Var signal = tape.constant(nn::Shape{1, model.signal_size()},
                                       std::vector<float>(state.features.begin(), state.features.begin() + model.signal_size()));
  const model::Gaussian dist = policy.action_distribution(signal);
  const int64_t A = policy.action_dim();
  choose_action(dist.mean.data(), dist.std.data(), A, mode, exploration_noise, rng, action);
  std::memcpy(state.action.data(), action, sizeof(float) * static_cast<size_t>(A));
}

void act_on_state(const PolicyLearner& policy, ActingState& state, const float* env_state, int64_t n, ActionMode mode,
                  double exploration_noise, nn::Tape& tape, Rng& rng, float* action) {
  const nn::ProductSignalHold hold;  // once for the step's products (nn/gemm.h)
  state.features.assign(env_state, env_state + n);
  tape.clear();
  const model::Gaussian dist = policy.action_distribution(tape.constant(nn::Shape{1, n}, state.features));
  const int64_t A = policy.action_dim();
  choose_action(dist.mean.data(), dist.std.data(), A, mode, exploration_noise, rng, action);
  std::memcpy(state.action.data(), action, sizeof(float) * static_cast<size_t>(A));
}

std::vector<float> encode_frame_stacks(const PolicyLearner& policy, const uint8_t* frames, int64_t steps, int depth,
                                       int height, int width) {
  const int64_t F = policy.observation_feature_size(), stack = 3LL * depth * height * width, chunk = 32;
  if (F <= 0) fail(DN_EINVAL, std::string("the ") + policy.kind() + " learner has no observation encoder of its own");
  std::vector<float> out(static_cast<size_t>(steps * F)), values;
  std::vector<uint8_t> one(static_cast<size_t>(stack));
  nn::Tape tape;
  for (int64_t t0 = 0; t0 < steps; t0 += chunk) {
    const int64_t n = std::min(chunk, steps - t0);
    values.resize(static_cast<size_t>(n * stack));
    for (int64_t i = 0; i < n; ++i) {
      stack_episode_frames(frames, t0 + i, depth, height, width, one.data());
      std::copy(one.begin(), one.end(), values.begin() + i * stack);
    }
    tape.clear();
    const nn::Var f = policy.observation_features(tape.constant(nn::Shape{n, stack}, values));
    std::copy_n(f.data(), n * F, out.begin() + t0 * F);
  }
  return out;
}

ActionMode test_action_mode(const std::string& test_policy) {
  return test_policy == "mean" ? ActionMode::Mean : ActionMode::Mode;
}

std::vector<float> state_features(const model::WorldModelFamily& model, const ActingState& state, size_t group) {
  const auto& groups = model.feature_groups();
  if (group >= groups.size()) return {};
  int64_t offset = 0;
  for (size_t g = 0; g < group; ++g) offset += groups[g].size;
  return std::vector<float>(state.features.begin() + offset, state.features.begin() + offset + groups[group].size);
}

}  // namespace dn::agent
