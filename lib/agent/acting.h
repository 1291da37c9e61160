// Acting in an environment with a trained model: filter each observation into the posterior latent
// state (one sampled step, as the reference agent does), then draw an action from the actor on x.
#pragma once

#include <string>
#include <vector>

#include "agent/actor_critic.h"
#include "model/world_model.h"

namespace dn::agent {

enum class ActionMode {
  Explore,  // tanh-Normal sample plus Gaussian exploration noise, clipped (training episodes)
  Mode,     // best of 100 samples by log-prob (test episodes, as SampleDist.mode)
  Sample,   // one tanh-Normal sample
  Mean,     // tanh of the Normal's mean: deterministic, the pre-squash mode (Dreamer v2/v3's test policy)
};

// The mode that config key test.policy names: "sample_mode" -> Mode, "mean" -> Mean.
ActionMode test_action_mode(const std::string& test_policy);

// Per-episode acting state: the last posterior (values) and the last action. Cheap; one per env/thread.
struct ActingState {
  std::vector<float> hx, sx, hy, sy, hz, sz;
  std::vector<float> action;  // a_{t-1}; zero at an episode start
  void reset(const model::LatentSizes& sizes, int64_t action_dim);
};

// Feed observation o_t (uint8 HWC) and write a_t. The model and actor are only read, so several threads
// may act with the same networks, each with its own ActingState, tape and rng.
void act(const model::WorldModel& model, const Actor& actor, ActingState& state, const uint8_t* frame, ActionMode mode,
         double exploration_noise, nn::Tape& tape, Rng& rng, float* action);

// The posterior features of the state (x: [h^x, s^x], y, z), for probes and embedders.
std::vector<float> state_features(const ActingState& state, char part);

}  // namespace dn::agent
