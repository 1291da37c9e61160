// Acting in an environment with a trained model: the world-model family filters each observation into
// its posterior features (one sampled step, as the reference agent does), then the policy learner's
// actor draws an action from the signal part.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "agent/policy_learner.h"
#include "model/family.h"

namespace dn::agent {

enum class ActionMode {
  Explore,  // tanh-Normal sample plus Gaussian exploration noise, clipped (training episodes)
  Mode,     // best of 100 samples by log-prob (test episodes, as SampleDist.mode)
  Sample,   // one tanh-Normal sample
  Mean,     // tanh of the Normal's mean: deterministic, the pre-squash mode (Dreamer v2/v3's test policy)
};

// The mode that config key test.policy names: "sample_mode" -> Mode, "mean" -> Mean.
// The observation encoder's features [steps, observation_feature_size()] of an episode's frames (uint8 HWC
// [steps, H, W, 3]), each step's stack of `depth` frames built as acting builds it (frame 0 repeated).
std::vector<float> encode_frame_stacks(const PolicyLearner& policy, const uint8_t* frames, int64_t steps, int depth,
                                       int height, int width);

ActionMode test_action_mode(const std::string& test_policy);

// Per-episode acting state: the family's filter state, the last action and the last features. One per
// env/thread; reset at every episode start.
struct ActingState {
  std::unique_ptr<model::FilterState> filter;
  std::vector<float> action;    // a_{t-1}; zero at an episode start
  std::vector<float> features;  // all feature groups of the last posterior (zero before the first step)
  // scope: what the filter computes; signal (the default) is all that acting needs. The actions are the
  // same either way (a family's noise branch draws from a stream of its own).
  void reset(const model::WorldModelFamily& model, model::FilterScope scope = model::FilterScope::signal);
  void reset(int64_t action_dim);  // no world model: acting on the env's state
};

// Feed observation o_t (uint8 HWC) and write a_t. The model and learner are only read, so several
// threads may act with the same networks, each with its own ActingState, tape and rng.
void act(const model::WorldModelFamily& model, const PolicyLearner& policy, ActingState& state, const uint8_t* frame,
         ActionMode mode, double exploration_noise, nn::Tape& tape, Rng& rng, float* action);

// Without a world model (model.kind = state): a_t from the env's true state s_t (state_size values).
void act_on_state(const PolicyLearner& policy, ActingState& state, const float* env_state, int64_t state_size,
                  ActionMode mode, double exploration_noise, nn::Tape& tape, Rng& rng, float* action);

// The action of `mode` from the actor's pre-tanh Gaussian (one row of A values each).
void choose_action(const float* mean, const float* std, int64_t action_dim, ActionMode mode, double exploration_noise,
                   Rng& rng, float* action);

// The features of group `group` (model.feature_groups() order) of the last posterior (zero before the
// first step); empty when the family has no such group.
std::vector<float> state_features(const model::WorldModelFamily& model, const ActingState& state, size_t group);

}  // namespace dn::agent
