/* examples/c/act.c: load a trained agent from a run directory and let it play episodes of the env it
 * was trained on, through the C API only.
 * Usage: example_act RUN_DIR [EPISODES [SEED]]. Prints each return and the mean; exits 0, or prints the
 * error and exits 1. */
#include <denoise/denoise.h>

#include <stdio.h>
#include <stdlib.h>

int main(int argc, char** argv) {
  const char* run = argc > 1 ? argv[1] : NULL;
  int episodes = argc > 2 ? atoi(argv[2]) : 2;
  unsigned long long seed = argc > 3 ? strtoull(argv[3], NULL, 10) : 0;
  dn_agent* agent = NULL;
  dn_agent_info info = DN_AGENT_INFO_INIT;
  dn_agent_state* state = NULL;
  dn_env* env = NULL;
  dn_step_result result = DN_STEP_RESULT_INIT;
  uint8_t* obs = NULL;
  float* action = NULL;
  size_t obs_size;
  double total = 0.0;
  int e, status = 1;

  if (!run || episodes < 1) {
    fprintf(stderr, "usage: example_act RUN_DIR [EPISODES [SEED]]\n");
    return 1;
  }
  /* The agent is read-only once loaded; the state holds one episode's latent belief and random stream. */
  if (dn_agent_load(&agent, run) != DN_OK || dn_agent_get_info(agent, &info) != DN_OK) goto fail;
  if (dn_agent_state_create(agent, seed, &state) != DN_OK) goto fail;
  obs_size = (size_t)info.obs_height * (size_t)info.obs_width * (size_t)info.obs_channels;
  obs = (uint8_t*)malloc(obs_size);
  action = (float*)malloc(sizeof(float) * (size_t)info.action_dim);
  if (!obs || !action) goto done;
  printf("agent trained on %s for %lld env steps\n", dn_agent_env_id(agent), (long long)info.env_steps);

  for (e = 0; e < episodes; ++e) {
    double episode_return = 0.0;
    if (dn_env_create(&env, dn_agent_env_id(agent), seed + (unsigned long long)e) != DN_OK) goto fail;
    if (dn_env_reset(env, obs, obs_size) != DN_OK || dn_agent_state_reset(state) != DN_OK) goto fail;
    result.terminated = result.truncated = 0;
    while (!result.terminated && !result.truncated) {
      if (dn_agent_act(agent, state, obs, obs_size, DN_ACT_MODE, action, (size_t)info.action_dim) != DN_OK) goto fail;
      if (dn_env_step(env, action, (size_t)info.action_dim, obs, obs_size, &result) != DN_OK) goto fail;
      episode_return += result.reward;
    }
    printf("episode %d (env seed %llu): return %.1f\n", e, seed + (unsigned long long)e, episode_return);
    total += episode_return;
    dn_env_destroy(env);
    env = NULL;
  }
  printf("mean return over %d episodes: %.2f\n", episodes, total / episodes);
  status = 0;
  goto done;
fail:
  fprintf(stderr, "example_act: %s\n", dn_last_error());
done:
  dn_env_destroy(env);
  dn_agent_state_destroy(state);
  dn_agent_destroy(agent);
  free(obs);
  free(action);
  return status;
}
