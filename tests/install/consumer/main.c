/* Builds against the installed headers and library; steps an env once. */
#include <denoise/denoise.h>

#include <stdio.h>

int main(void) {
  dn_env* env = NULL;
  float action[2] = {0.1f, 0.2f};
  dn_step_result r = DN_STEP_RESULT_INIT;
  if (dn_env_create(&env, "reacher_easy", 1) != DN_OK || dn_env_reset(env, NULL, 0) != DN_OK ||
      dn_env_step(env, action, 2, NULL, 0, &r) != DN_OK) {
    fprintf(stderr, "consumer: %s\n", dn_last_error());
    dn_env_destroy(env);
    return 1;
  }
  dn_env_destroy(env);
  printf("consumer: denoise %s (headers %s), one step, episode_step %d\n", dn_version_string(), DN_VERSION_STRING,
         r.episode_step);
  return r.episode_step == 1 ? 0 : 1;
}
