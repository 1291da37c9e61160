// One episode played by a loaded agent, recorded for the analysis commands (visualize, probe).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cli/common.h"

namespace dn::cli {

// An agent handle destroyed on scope exit, with its info. The analysis commands read a world model's
// latents and decodes: a run without one (`--model state`) is refused here, naming why.
struct Agent {
  explicit Agent(const std::string& run) {
    check(dn_agent_load(&agent, run.c_str()));
    check(dn_agent_get_info(agent, &info));
    if (info.state_dim > 0) {
      dn_agent_destroy(agent);
      throw CliError(run + " was trained with --model state: it has no world model, so no latents to probe or decode");
    }
  }
  ~Agent() { dn_agent_destroy(agent); }
  Agent(const Agent&) = delete;
  Agent& operator=(const Agent&) = delete;
  dn_agent* agent = nullptr;
  dn_agent_info info = DN_AGENT_INFO_INIT;
};

// steps = frames observed: o_0 (reset) ... o_T (after the last action). actions has `steps` rows with
// row t = a_{t-1} (row 0 zero), as dn_agent_encode_sequence takes them. state / noise rows are read
// after each frame.
struct Episode {
  int64_t steps = 0;
  std::vector<uint8_t> frames;
  std::vector<float> actions;
  std::vector<double> state, noise;
  int64_t state_dim = 0, noise_dim = 0;
  double total_reward = 0;
};

inline Episode play_episode(const Agent& a, const std::string& env_id, uint64_t seed, int32_t mode) {
  Env env(env_id, seed, a.info.action_repeat, a.info.obs_height);  // the agent's render size
  if (env.info().action_dim != a.info.action_dim || env.info().obs_height != a.info.obs_height ||
      env.info().obs_width != a.info.obs_width)
    throw CliError("env " + env_id + " does not match the agent's action or image size");
  dn_agent_state* raw = nullptr;
  check(dn_agent_state_create(a.agent, seed, &raw));
  std::unique_ptr<dn_agent_state, void (*)(dn_agent_state*)> state(raw, dn_agent_state_destroy);
  Episode e;
  e.state_dim = env.info().state_dim;
  e.noise_dim = env.info().noise_state_dim;
  const size_t frame = env.obs_size(), A = static_cast<size_t>(a.info.action_dim);
  std::vector<uint8_t> obs(frame);
  std::vector<float> action(A, 0.0f);
  auto record = [&] {
    e.frames.insert(e.frames.end(), obs.begin(), obs.end());
    e.actions.insert(e.actions.end(), action.begin(), action.end());
    e.state.resize(e.state.size() + static_cast<size_t>(e.state_dim));
    if (e.state_dim) check(dn_env_get_state(env.get(), e.state.data() + e.state.size() - e.state_dim, e.state_dim));
    e.noise.resize(e.noise.size() + static_cast<size_t>(e.noise_dim));
    if (e.noise_dim) check(dn_env_get_noise_state(env.get(), e.noise.data() + e.noise.size() - e.noise_dim, e.noise_dim));
    ++e.steps;
  };
  check(dn_env_reset(env.get(), obs.data(), obs.size()));
  record();
  dn_step_result r = DN_STEP_RESULT_INIT;
  do {
    check(dn_agent_act(a.agent, state.get(), obs.data(), obs.size(), mode, action.data(), action.size()));
    check(dn_env_step(env.get(), action.data(), action.size(), obs.data(), obs.size(), &r));
    e.total_reward += r.reward;
    record();
  } while (!r.terminated && !r.truncated);
  return e;
}

}  // namespace dn::cli
