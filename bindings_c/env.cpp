// C handles over dn::envs::Environment.
#include "denoise/env.h"

#include <cstddef>

#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"
#include "envs/registry.h"

struct dn_env {
  std::unique_ptr<dn::envs::Environment> impl;
};

using dn::capi::guard;
using dn::capi::require;

extern "C" {

DN_API size_t dn_env_count(void) {
  size_t n = 0;
  guard(__func__, [&] { n = dn::envs::registered_envs().size(); });
  return n;
}

DN_API const char* dn_env_id(size_t i) {
  const char* id = nullptr;
  guard(__func__, [&] {
    const auto& envs = dn::envs::registered_envs();
    if (i < envs.size()) id = envs[i].id.c_str();
  });
  return id;
}

DN_API dn_status dn_env_params_init_size(dn_env_params* params, uint32_t struct_size) {
  return dn::capi::init_size(__func__, params, struct_size, dn_env_params{sizeof(dn_env_params), nullptr, 1000, 0, 0, 0, 0, 0});
}

DN_API dn_status dn_env_create_with_params(dn_env** out, const char* env_id, uint64_t seed,
                                           const dn_env_params* params) {
  return guard(__func__, [&] {
    require(out, "out");
    *out = nullptr;
    require(env_id, "env_id");
    dn::envs::EnvParams p;
    if (params) {
      dn_env_params given;
      dn_env_params_init(&given);
      given = dn::capi::read_struct(params, given);  // 0.1's struct has no action_repeat: 0, the env's own
      if (given.video_dir) p.video_dir = given.video_dir;
      if (given.video_frames < 1) dn::fail(DN_EINVAL, "dn_env_params.video_frames must be >= 1");
      p.video_frames = given.video_frames;
      p.video_restart_each_episode = given.video_restart_each_episode != 0;
      p.action_repeat = given.action_repeat;  // make_env checks it
      p.image_size = given.image_size;
    }
    auto env = std::make_unique<dn_env>();
    env->impl = dn::envs::make_env(env_id, seed, p);
    *out = env.release();
  });
}

DN_API dn_status dn_env_create(dn_env** out, const char* env_id, uint64_t seed) {
  return dn_env_create_with_params(out, env_id, seed, nullptr);
}

DN_API void dn_env_destroy(dn_env* env) {
  guard(__func__, [&] { delete env; });
}

DN_API dn_status dn_env_get_info(const dn_env* env, dn_env_info* out) {
  return guard(__func__, [&] {
    require(env, "env");
    require(out, "out");
    const auto i = env->impl->info();
    dn::capi::write_struct(out, dn_env_info{sizeof(dn_env_info), i.action_dim, i.obs_height, i.obs_width,
                                            i.obs_channels, i.state_dim, i.noise_state_dim, i.max_episode_steps,
                                            i.action_repeat, i.control_timestep, i.physics_timestep});
  });
}

DN_API dn_status dn_env_reset(dn_env* env, uint8_t* obs, size_t obs_size) {
  return guard(__func__, [&] {
    require(env, "env");
    env->impl->reset(obs, obs_size);
  });
}

DN_API dn_status dn_env_step(dn_env* env, const float* action, size_t action_dim, uint8_t* obs,
                             size_t obs_size, dn_step_result* out) {
  return guard(__func__, [&] {
    require(env, "env");
    require(out, "out");
    dn::capi::struct_bytes<dn_step_result>(out->struct_size);  // refused before the env moves
    const auto r = env->impl->step(action, action_dim, obs, obs_size);
    dn::capi::write_struct(out, dn_step_result{sizeof(dn_step_result), static_cast<float>(r.reward),
                                               r.terminated ? 1 : 0, r.truncated ? 1 : 0, r.episode_step});
  });
}

DN_API dn_status dn_env_render_noiseless(dn_env* env, uint8_t* obs, size_t obs_size) {
  return guard(__func__, [&] {
    require(env, "env");
    env->impl->render_noiseless(obs, obs_size);
  });
}

DN_API dn_status dn_env_get_state(const dn_env* env, double* out, size_t n) {
  return guard(__func__, [&] {
    require(env, "env");
    env->impl->state(out, n);
  });
}

DN_API dn_status dn_env_get_noise_state(const dn_env* env, double* out, size_t n) {
  return guard(__func__, [&] {
    require(env, "env");
    env->impl->noise_state(out, n);
  });
}

DN_API const char* dn_env_noise_state_name(const dn_env* env, size_t i) {
  const char* name = nullptr;
  guard(__func__, [&] {
    require(env, "env");
    const auto& names = env->impl->noise_state_names();
    if (i < names.size()) name = names[i].c_str();
  });
  return name;
}

}  // extern "C"
