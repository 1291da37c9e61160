/* examples/c/rollout.c: one random-action episode of an environment through the C API.
 * Usage: example_rollout [ENV_ID [SEED]]. Prints the return and exits 0, or prints the error and exits 1. */
#include <denoise/denoise.h>

#include <stdio.h>
#include <stdlib.h>

static float uniform_action(unsigned long long* state) {
  /* A tiny LCG is enough for an example; the library's own streams are SplitMix/xoshiro. */
  *state = *state * 6364136223846793005ULL + 1442695040888963407ULL;
  return (float)((double)(*state >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0);
}

int main(int argc, char** argv) {
  const char* env_id = argc > 1 ? argv[1] : "reacher_easy";
  unsigned long long seed = argc > 2 ? strtoull(argv[2], NULL, 10) : 0;
  dn_env* env = NULL;
  dn_env_info info = DN_ENV_INFO_INIT;
  dn_step_result result = DN_STEP_RESULT_INIT;
  uint8_t* obs = NULL;
  float* action = NULL;
  size_t obs_size, i;
  double episode_return = 0.0;
  int status = 1;

  if (dn_env_create(&env, env_id, seed) != DN_OK || dn_env_get_info(env, &info) != DN_OK) goto fail;
  obs_size = (size_t)info.obs_height * (size_t)info.obs_width * (size_t)info.obs_channels;
  obs = (uint8_t*)malloc(obs_size);
  action = (float*)malloc(sizeof(float) * (size_t)info.action_dim);
  if (!obs || !action) goto done;
  if (dn_env_reset(env, obs, obs_size) != DN_OK) goto fail;
  do {
    for (i = 0; i < (size_t)info.action_dim; ++i) action[i] = uniform_action(&seed);
    if (dn_env_step(env, action, (size_t)info.action_dim, obs, obs_size, &result) != DN_OK) goto fail;
    episode_return += result.reward;
  } while (!result.terminated && !result.truncated);
  printf("%s: return %.1f over %d agent steps (denoise %s)\n", env_id, episode_return, result.episode_step,
         dn_version_string());
  status = 0;
  goto done;
fail:
  fprintf(stderr, "error: %s\n", dn_last_error());
done:
  free(obs);
  free(action);
  dn_env_destroy(env);
  return status;
}
