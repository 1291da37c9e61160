// C handles over a loaded agent and its per-episode acting states.
#include "denoise/agent.h"

#include <cstring>
#include <memory>

#include "agent/acting.h"
#include "bindings_c/guard.h"
#include "bindings_c/agent_handle.h"
#include "train/episode_runner.h"
#include "train/loaded_agent.h"
#include "train/run_env.h"

struct dn_agent_state {
  const dn_agent* agent;
  dn::agent::ActingState acting;
  dn::nn::Tape tape;
  dn::Rng rng;
};

using dn::capi::check_buffer;
using dn::capi::check_struct_size;
using dn::capi::guard;
using dn::capi::require;

namespace {
dn::agent::ActionMode action_mode(int32_t mode) {
  switch (mode) {
    case DN_ACT_MODE: return dn::agent::ActionMode::Mode;
    case DN_ACT_SAMPLE: return dn::agent::ActionMode::Sample;
    case DN_ACT_EXPLORE: return dn::agent::ActionMode::Explore;
    case DN_ACT_MEAN: return dn::agent::ActionMode::Mean;
    default: dn::fail(DN_EINVAL, "unknown act mode " + std::to_string(mode));
  }
}
}  // namespace

extern "C" {

DN_API dn_status dn_agent_load(dn_agent** out, const char* path) {
  return guard(__func__, [&] {
    require(out, "out");
    *out = nullptr;
    require(path, "run_or_checkpoint");
    auto a = std::make_unique<dn_agent>();
    a->impl = dn::train::LoadedAgent::load(path);
    *out = a.release();
  });
}

DN_API void dn_agent_destroy(dn_agent* agent) {
  guard(__func__, [&] { delete agent; });
}

DN_API dn_status dn_agent_get_info(const dn_agent* agent, dn_agent_info* out) {
  return guard(__func__, [&] {
    require(agent, "agent");
    require(out, "out");
    check_struct_size(out->struct_size, sizeof(dn_agent_info), "dn_agent_info");
    const auto& i = agent->impl->env_info;
    const auto& groups = agent->impl->nets->model->feature_groups();
    auto group_size = [&](size_t g) { return static_cast<int32_t>(g < groups.size() ? groups[g].size : 0); };
    *out = dn_agent_info{sizeof(dn_agent_info),
                         i.action_dim,
                         i.obs_height,
                         i.obs_width,
                         i.obs_channels,
                         group_size(0),
                         group_size(1),
                         group_size(2),
                         agent->impl->env_steps,
                         dn::agent::test_action_mode(agent->impl->config.get_string("test.policy")) ==
                                 dn::agent::ActionMode::Mean
                             ? DN_ACT_MEAN
                             : DN_ACT_MODE,
                         i.action_repeat};
  });
}

DN_API const char* dn_agent_env_id(const dn_agent* agent) {
  return agent ? agent->impl->config.get_string("env.id").c_str() : nullptr;
}

DN_API dn_status dn_agent_state_create(const dn_agent* agent, uint64_t seed, dn_agent_state** out) {
  return guard(__func__, [&] {
    require(out, "out");
    *out = nullptr;
    require(agent, "agent");
    auto s = std::make_unique<dn_agent_state>();
    s->agent = agent;
    s->rng.reseed(seed);
    s->acting.reset(*agent->impl->nets->model);
    *out = s.release();
  });
}

DN_API void dn_agent_state_destroy(dn_agent_state* state) {
  guard(__func__, [&] { delete state; });
}

DN_API dn_status dn_agent_state_reset(dn_agent_state* state) {
  return guard(__func__, [&] {
    require(state, "state");
    state->acting.reset(*state->agent->impl->nets->model);
  });
}

DN_API dn_status dn_agent_act(const dn_agent* agent, dn_agent_state* state, const uint8_t* obs, size_t obs_size,
                              int32_t mode, float* action, size_t action_dim) {
  return guard(__func__, [&] {
    require(agent, "agent");
    require(state, "state");
    require(obs, "obs");
    require(action, "action");
    if (state->agent != agent) dn::fail(DN_EINVAL, "the state was created for another agent");
    const auto& a = *agent->impl;
    const size_t needed = static_cast<size_t>(a.env_info.obs_height) * a.env_info.obs_width * a.env_info.obs_channels;
    if (obs_size < needed)
      dn::fail(DN_EBUFSIZE, "observation of " + std::to_string(obs_size) + " bytes, " + std::to_string(needed) + " needed");
    if (action_dim != static_cast<size_t>(a.env_info.action_dim))
      dn::fail(DN_EINVAL, "action_dim is " + std::to_string(action_dim) + ", the agent acts in " +
                              std::to_string(a.env_info.action_dim) + " dimensions");
    const dn::agent::ActionMode m = action_mode(mode);
    dn::agent::act(*a.nets->model, *a.nets->policy, state->acting, obs, m,
                   a.config.get_float("train.exploration_noise"), state->tape, state->rng, action);
  });
}

DN_API dn_status dn_agent_state_features(const dn_agent_state* state, int32_t part, float* out, size_t n) {
  return guard(__func__, [&] {
    require(state, "state");
    if (part < DN_LATENT_X || part > DN_LATENT_Z) dn::fail(DN_EINVAL, "unknown latent part " + std::to_string(part));
    const std::vector<float> f =
        dn::agent::state_features(*state->agent->impl->nets->model, state->acting, static_cast<size_t>(part));
    if (f.empty()) return;
    require(out, "out");
    if (n < f.size()) dn::fail(DN_EBUFSIZE, "features need " + std::to_string(f.size()) + " floats");
    std::memcpy(out, f.data(), f.size() * sizeof(float));
  });
}

DN_API void dn_eval_params_init(dn_eval_params* p) {
  if (p) *p = dn_eval_params DN_EVAL_PARAMS_INIT;
}

DN_API dn_status dn_agent_evaluate(const dn_agent* agent, const dn_eval_params* params, double* returns, size_t n,
                                   double* random_returns, size_t random_n) {
  return guard(__func__, [&] {
    require(agent, "agent");
    require(returns, "returns");
    dn_eval_params p;
    dn_eval_params_init(&p);
    if (params) {
      check_struct_size(params->struct_size, sizeof(dn_eval_params), "dn_eval_params");
      p = *params;
    }
    if (p.episodes < 1) dn::fail(DN_EINVAL, "episodes must be >= 1");
    check_buffer(n, static_cast<size_t>(p.episodes), "returns");
    if (p.random_baseline) {
      require(random_returns, "random_returns (random_baseline is set)");
      check_buffer(random_n, static_cast<size_t>(p.episodes), "random_returns");
    }
    const auto& a = *agent->impl;
    dn::train::Config config = a.config;
    if (p.env_id) {
      config.set("env.id", p.env_id);
      const auto info = dn::train::make_run_env(config, 0)->info();
      if (info.action_dim != a.env_info.action_dim || info.obs_height != a.env_info.obs_height ||
          info.obs_width != a.env_info.obs_width)
        dn::fail(DN_EINVAL, std::string("env ") + p.env_id + " does not match the agent's action or image size");
    }
    dn::train::EvalOptions o;
    o.episodes = p.episodes;
    o.seed = p.seed;
    o.mode = p.mode < 0 ? dn::agent::test_action_mode(a.config.get_string("test.policy")) : action_mode(p.mode);
    o.threads = p.threads;
    o.random_baseline = p.random_baseline != 0;
    if (p.on_frame) {
      const size_t frame_size = static_cast<size_t>(a.env_info.obs_height) * a.env_info.obs_width * a.env_info.obs_channels;
      o.on_frame = [&p, frame_size](int episode, const uint8_t* frame) { p.on_frame(p.user, episode, frame, frame_size); };
    }
    const dn::train::EvalResult r = dn::train::run_test_episodes(config, *a.nets, o);
    std::copy(r.returns.begin(), r.returns.end(), returns);
    if (o.random_baseline) std::copy(r.random_returns.begin(), r.random_returns.end(), random_returns);
  });
}

}  // extern "C"
