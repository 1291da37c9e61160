// C handles over a loaded agent and its per-episode acting states.
#include "denoise/agent.h"

#include <cstddef>
#include <cstring>
#include <memory>

#include "agent/acting.h"
#include "agent/frame_stack.h"
#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"
#include "bindings_c/agent_handle.h"
#include "train/episode_runner.h"
#include "train/loaded_agent.h"
#include "train/run_env.h"

struct dn_agent_state {
  const dn_agent* agent;
  dn::agent::ActingState acting;
  dn::nn::Tape tape;
  dn::Rng rng;
  // Agents that act on frame stacks (model.kind = curl): the episode's last frames; the first frame
  // after a reset fills the stack.
  std::unique_ptr<dn::agent::FrameStack> stack;
  bool stack_started = false;
  std::vector<float> stacked;
};

using dn::capi::check_buffer;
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
void reset_acting(const dn::train::LoadedAgent& a, dn_agent_state& s) {
  if (!a.nets->model)
    s.acting.reset(a.env_info.action_dim);
  else
    s.acting.reset(*a.nets->model, dn::model::FilterScope::all);  // dn_agent_state_features reads every group
  if (a.nets->acts_on_frames() && !s.stack)
    s.stack = std::make_unique<dn::agent::FrameStack>(a.env_info.obs_height, a.env_info.obs_width, a.nets->frames());
  s.stack_started = false;
}

// The agent behind an act call, after the checks both act calls share.
const dn::train::LoadedAgent& acting_agent(const dn_agent* agent, const dn_agent_state* state, const void* observation,
                                           const char* observation_name) {
  require(agent, "agent");
  require(state, "state");
  require(observation, observation_name);
  if (state->agent != agent) dn::fail(DN_EINVAL, "the state was created for another agent");
  return *agent->impl;
}

void check_action(const dn::train::LoadedAgent& a, const float* action, size_t action_dim) {
  require(action, "action");
  if (action_dim != static_cast<size_t>(a.env_info.action_dim))
    dn::fail(DN_EINVAL, "action_dim is " + std::to_string(action_dim) + ", the agent acts in " +
                            std::to_string(a.env_info.action_dim) + " dimensions");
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
    if (a->impl->nets->model) a->decode_views = a->impl->nets->model->decode_views();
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
    dn::capi::struct_bytes<dn_agent_info>(out->struct_size);
    const auto& i = agent->impl->env_info;
    const auto& nets = *agent->impl->nets;
    const std::vector<dn::model::FeatureGroup> groups = nets.feature_groups();
    auto group_size = [&](size_t g) { return static_cast<int32_t>(g < groups.size() ? groups[g].size : 0); };
    const dn_agent_info info{sizeof(dn_agent_info),
                         i.action_dim,
                         i.obs_height,
                         i.obs_width,
                         i.obs_channels,
                         group_size(0),
                         group_size(1),
                         group_size(2),
                         agent->impl->env_steps,
                         dn::agent::test_action_mode(agent->impl->settings.test.policy) ==
                                 dn::agent::ActionMode::Mean
                             ? DN_ACT_MEAN
                             : DN_ACT_MODE,
                         i.action_repeat,
                         nets.acts_on_state() ? i.state_dim : 0};
    dn::capi::write_struct(out, info);  // 0.1-0.3's struct ends before state_dim
  });
}

DN_API const char* dn_agent_env_id(const dn_agent* agent) {
  return agent ? agent->impl->settings.env.id.c_str() : nullptr;
}

DN_API dn_status dn_agent_state_create(const dn_agent* agent, uint64_t seed, dn_agent_state** out) {
  return guard(__func__, [&] {
    require(out, "out");
    *out = nullptr;
    require(agent, "agent");
    auto s = std::make_unique<dn_agent_state>();
    s->agent = agent;
    s->rng.reseed(seed);
    reset_acting(*agent->impl, *s);
    *out = s.release();
  });
}

DN_API void dn_agent_state_destroy(dn_agent_state* state) {
  guard(__func__, [&] { delete state; });
}

DN_API dn_status dn_agent_state_reset(dn_agent_state* state) {
  return guard(__func__, [&] {
    require(state, "state");
    reset_acting(*state->agent->impl, *state);
  });
}

DN_API dn_status dn_agent_act(const dn_agent* agent, dn_agent_state* state, const uint8_t* obs, size_t obs_size,
                              int32_t mode, float* action, size_t action_dim) {
  return guard(__func__, [&] {
    const auto& a = acting_agent(agent, state, obs, "obs");
    if (a.nets->acts_on_state())
      dn::fail(DN_EINVAL, "this agent acts on the env's state (model.kind = state): use dn_agent_act_state");
    const size_t needed = static_cast<size_t>(a.env_info.obs_height) * a.env_info.obs_width * a.env_info.obs_channels;
    if (obs_size < needed)
      dn::fail(DN_EBUFSIZE, "observation of " + std::to_string(obs_size) + " bytes, " + std::to_string(needed) + " needed");
    check_action(a, action, action_dim);
    const dn::agent::ActionMode m = action_mode(mode);
    if (a.nets->acts_on_frames()) {
      if (state->stack_started)
        state->stack->push(obs);
      else
        state->stack->reset(obs);
      state->stack_started = true;
      state->stacked.assign(state->stack->observation().begin(), state->stack->observation().end());
      dn::agent::act_on_state(*a.nets->policy, state->acting, state->stacked.data(), static_cast<int64_t>(state->stacked.size()),
                              m, a.settings.train.exploration_noise, state->tape, state->rng, action);
      return;
    }
    dn::agent::act(*a.nets->model, *a.nets->policy, state->acting, obs, m,
                   a.settings.train.exploration_noise, state->tape, state->rng, action);
  });
}

DN_API dn_status dn_agent_act_state(const dn_agent* agent, dn_agent_state* state, const double* env_state, size_t n,
                                    int32_t mode, float* action, size_t action_dim) {
  return guard(__func__, [&] {
    const auto& a = acting_agent(agent, state, env_state, "env_state");
    if (!a.nets->acts_on_state())
      dn::fail(DN_EINVAL, "this agent acts on images (model.kind = " + a.settings.model_kind + "): use dn_agent_act");
    check_buffer(n, static_cast<size_t>(a.env_info.state_dim), "env_state");
    check_action(a, action, action_dim);
    const dn::agent::ActionMode m = action_mode(mode);
    std::vector<float> s(env_state, env_state + a.env_info.state_dim);
    dn::agent::act_on_state(*a.nets->policy, state->acting, s.data(), a.env_info.state_dim, m,
                            a.settings.train.exploration_noise, state->tape, state->rng, action);
  });
}

DN_API dn_status dn_agent_state_features(const dn_agent_state* state, int32_t part, float* out, size_t n) {
  return guard(__func__, [&] {
    require(state, "state");
    if (part < DN_LATENT_X || part > DN_LATENT_Z) dn::fail(DN_EINVAL, "unknown latent part " + std::to_string(part));
    const auto& nets = *state->agent->impl->nets;
    // A state agent's only "features" are the state it last acted on (part x).
    // A frame-stack agent's: none (its encoder's features are not exposed here yet).
    const std::vector<float> f = nets.acts_on_state() ? (part == DN_LATENT_X ? state->acting.features : std::vector<float>{})
                                 : !nets.model       ? std::vector<float>{}
                                                     : dn::agent::state_features(*nets.model, state->acting, static_cast<size_t>(part));
    if (f.empty()) return;
    require(out, "out");
    if (n < f.size()) dn::fail(DN_EBUFSIZE, "features need " + std::to_string(f.size()) + " floats");
    std::memcpy(out, f.data(), f.size() * sizeof(float));
  });
}

DN_API dn_status dn_eval_params_init_size(dn_eval_params* p, uint32_t struct_size) {
  return dn::capi::init_size(__func__, p, struct_size, dn_eval_params DN_EVAL_PARAMS_INIT);
}

DN_API dn_status dn_agent_evaluate(const dn_agent* agent, const dn_eval_params* params, double* returns, size_t n,
                                   double* random_returns, size_t random_n) {
  return guard(__func__, [&] {
    require(agent, "agent");
    require(returns, "returns");
    dn_eval_params p;
    dn_eval_params_init(&p);
    if (params) {
      p = dn::capi::read_struct(params, p);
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
      const auto info = dn::train::make_run_env(dn::train::run_settings(config), 0)->info();
      if (info.action_dim != a.env_info.action_dim || info.obs_height != a.env_info.obs_height ||
          info.obs_width != a.env_info.obs_width)
        dn::fail(DN_EINVAL, std::string("env ") + p.env_id + " does not match the agent's action or image size");
    }
    dn::train::EvalOptions o;
    o.episodes = p.episodes;
    o.seed = p.seed;
    o.mode = p.mode < 0 ? dn::agent::test_action_mode(a.settings.test.policy) : action_mode(p.mode);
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
