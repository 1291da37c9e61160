/* The C API from C99: create, reset, step, state, and every documented error path. */
#include <denoise/denoise.h>

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "expect.h"

int main(void) {
  dn_env* env = NULL;
  dn_env* unknown = (dn_env*)&passed; /* overwritten with NULL on failure */
  dn_env_info info = DN_ENV_INFO_INIT;
  dn_step_result result = DN_STEP_RESULT_INIT;
  size_t obs_size, i, found = 0;
  uint8_t* obs;
  float action[2] = {0.25f, -0.5f};
  double state[8], state_after[8];
  int distinct = 0;

  /* Status strings and versions. */
  EXPECT(contains(dn_status_string(DN_EINVAL), "DN_EINVAL"));
  EXPECT(contains(dn_status_string(12345), "unknown"));
  EXPECT(dn_last_error() != NULL);
  EXPECT(strcmp(dn_version_string(), DN_VERSION_STRING) == 0);

  /* Registry. */
  EXPECT(dn_env_count() >= 2);
  for (i = 0; i < dn_env_count(); ++i)
    if (strcmp(dn_env_id(i), "reacher_easy") == 0 || strcmp(dn_env_id(i), "reacher_easy_noiseless") == 0) ++found;
  EXPECT(found == 2);
  EXPECT(dn_env_id(dn_env_count()) == NULL);

  /* Creation errors. */
  EXPECT(dn_env_create(NULL, "reacher_easy", 0) == DN_EINVAL);
  EXPECT(dn_env_create(&unknown, NULL, 0) == DN_EINVAL);
  EXPECT(dn_env_create(&unknown, "no_such_env", 0) == DN_ENOTFOUND);
  EXPECT(unknown == NULL);
  EXPECT(contains(dn_last_error(), "no_such_env") && contains(dn_last_error(), "reacher_easy_noiseless"));
  dn_env_destroy(NULL); /* a no-op */

  EXPECT(dn_env_create(&env, "reacher_easy", 123) == DN_OK);
  if (!env) {
    printf("%d passed, %d failed\n", passed, failed + 1);
    return 1;
  }

  /* Info and struct_size versioning. */
  EXPECT(dn_env_get_info(env, &info) == DN_OK);
  EXPECT(info.action_dim == 2 && info.obs_height == 64 && info.obs_width == 64 && info.obs_channels == 3);
  EXPECT(info.state_dim == 8 && info.max_episode_steps == 500 && info.action_repeat == 2);
  EXPECT(fabs(info.control_timestep - 0.02) < 1e-12 && fabs(info.physics_timestep - 0.02) < 1e-12);
  {
    dn_env_info bad = DN_ENV_INFO_INIT;
    bad.struct_size -= 4; /* a size no release had */
    EXPECT(dn_env_get_info(env, &bad) == DN_EVERSION);
    EXPECT(contains(dn_last_error(), "struct_size"));
    EXPECT(dn_env_get_info(NULL, &info) == DN_EINVAL);
    EXPECT(dn_env_get_info(env, NULL) == DN_EINVAL);
  }
  obs_size = (size_t)info.obs_height * (size_t)info.obs_width * (size_t)info.obs_channels;
  obs = (uint8_t*)malloc(obs_size);

  /* Order: no step and no state before reset. */
  EXPECT(dn_env_step(env, action, 2, obs, obs_size, &result) == DN_ESTATE);
  EXPECT(contains(dn_last_error(), "reset"));
  EXPECT(dn_env_get_state(env, state, 8) == DN_ESTATE);

  /* Buffers. */
  EXPECT(dn_env_reset(env, obs, obs_size - 1) == DN_EBUFSIZE);
  EXPECT(contains(dn_last_error(), "12288"));
  EXPECT(dn_env_reset(NULL, obs, obs_size) == DN_EINVAL);
  EXPECT(dn_env_reset(env, obs, obs_size) == DN_OK);
  for (i = 3; i < obs_size; i += 3)
    if (memcmp(obs, obs + i, 3) != 0) ++distinct;
  EXPECT(distinct > 100); /* not one colour */
  EXPECT(dn_env_get_state(env, state, 7) == DN_EBUFSIZE);
  EXPECT(dn_env_get_state(env, NULL, 8) == DN_EINVAL);
  EXPECT(dn_env_get_state(env, state, 8) == DN_OK);

  /* Bad actions leave the env unchanged. */
  {
    float nan_action[2];
    nan_action[0] = 0.0f;
    nan_action[1] = (float)NAN;
    EXPECT(dn_env_step(env, nan_action, 2, obs, obs_size, &result) == DN_EINVAL);
    EXPECT(contains(dn_last_error(), "NaN"));
    nan_action[1] = (float)INFINITY;
    EXPECT(dn_env_step(env, nan_action, 2, obs, obs_size, &result) == DN_EINVAL);
    EXPECT(dn_env_step(env, action, 1, obs, obs_size, &result) == DN_EINVAL);
    EXPECT(dn_env_step(env, NULL, 2, obs, obs_size, &result) == DN_EINVAL);
    EXPECT(dn_env_step(env, action, 2, obs, 100, &result) == DN_EBUFSIZE);
    EXPECT(dn_env_step(env, action, 2, NULL, 5, &result) == DN_EINVAL);
    EXPECT(dn_env_step(env, action, 2, obs, obs_size, NULL) == DN_EINVAL);
    {
      dn_step_result bad = DN_STEP_RESULT_INIT;
      bad.struct_size = 3;
      EXPECT(dn_env_step(env, action, 2, obs, obs_size, &bad) == DN_EVERSION);
    }
    EXPECT(dn_env_get_state(env, state_after, 8) == DN_OK);
    EXPECT(memcmp(state, state_after, sizeof state) == 0);
  }

  /* A whole episode: reward in [0, 2] per agent step, truncation at 500. */
  {
    int steps = 0, bad_reward = 0;
    do {
      EXPECT(dn_env_step(env, action, 2, obs, obs_size, &result) == DN_OK);
      if (result.reward < 0.0f || result.reward > 2.0f) ++bad_reward;
      ++steps;
    } while (!result.truncated && !result.terminated && steps < 1000);
    EXPECT(steps == 500 && result.episode_step == 500 && result.truncated == 1 && result.terminated == 0);
    EXPECT(bad_reward == 0);
    EXPECT(dn_env_step(env, action, 2, obs, obs_size, &result) == DN_ESTATE);
    EXPECT(dn_env_get_state(env, state_after, 8) == DN_OK);
    EXPECT(memcmp(state, state_after, sizeof state) != 0); /* the arm moved */
  }
  /* Physics only: NULL observation. */
  EXPECT(dn_env_reset(env, NULL, 0) == DN_OK);
  EXPECT(dn_env_step(env, action, 2, NULL, 0, &result) == DN_OK);

  /* Noise state: none for the noiseless env. */
  EXPECT(info.noise_state_dim == 0);
  EXPECT(dn_env_get_noise_state(env, NULL, 0) == DN_OK);
  EXPECT(dn_env_noise_state_name(env, 0) == NULL);
  free(obs);
  dn_env_destroy(env);

  /* Params and the distractor variants. */
  {
    dn_env_params params;
    dn_env* noisy = NULL;
    double noise[3];
    dn_env_params_init(&params);
    EXPECT(params.struct_size == sizeof params && params.video_dir == NULL && params.video_frames == 1000);
    params.video_dir = "/nonexistent/videos";
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy_video_background", 1, &params) == DN_ENOTFOUND);
    EXPECT(contains(dn_last_error(), "/nonexistent/videos"));
    EXPECT(noisy == NULL);
    params.video_dir = NULL;
    params.video_frames = 0;
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy_video_background", 1, &params) == DN_EINVAL);
    params.video_frames = 100;
    params.struct_size = 4;
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy_video_background", 1, &params) == DN_EVERSION);
    params.struct_size = sizeof params;
    /* The action repeat: 0 is the env's own (2); 4 gives 250 agent steps; negative is refused. */
    EXPECT(params.action_repeat == 0);
    params.action_repeat = -1;
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy", 1, &params) == DN_EINVAL);
    EXPECT(contains(dn_last_error(), "action_repeat"));
    EXPECT(noisy == NULL);
    params.action_repeat = 4;
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy", 1, &params) == DN_OK);
    if (noisy) {
      dn_env_info repeat_info = DN_ENV_INFO_INIT;
      EXPECT(dn_env_get_info(noisy, &repeat_info) == DN_OK);
      EXPECT(repeat_info.action_repeat == 4 && repeat_info.max_episode_steps == 250);
    }
    dn_env_destroy(noisy);
    noisy = NULL;
    /* A caller built against 0.1 (its struct ends before action_repeat) gets the env's own repeat. */
    params.struct_size = (uint32_t)offsetof(dn_env_params, action_repeat);
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy", 1, &params) == DN_OK);
    if (noisy) {
      dn_env_info repeat_info = DN_ENV_INFO_INIT;
      EXPECT(dn_env_get_info(noisy, &repeat_info) == DN_OK && repeat_info.action_repeat == 2);
    }
    dn_env_destroy(noisy);
    noisy = NULL;
    params.struct_size = sizeof params;
    params.action_repeat = 0;
    EXPECT(dn_env_create_with_params(&noisy, "reacher_easy_video_background_noisy_sensor", 1, &params) == DN_OK);
    if (noisy) {
      dn_env_info noisy_info = DN_ENV_INFO_INIT;
      EXPECT(dn_env_get_info(noisy, &noisy_info) == DN_OK && noisy_info.noise_state_dim == 3);
      EXPECT(strcmp(dn_env_noise_state_name(noisy, 0), "background/frame_index") == 0);
      EXPECT(strcmp(dn_env_noise_state_name(noisy, 2), "sensor/offset") == 0);
      EXPECT(dn_env_get_noise_state(noisy, noise, 3) == DN_ESTATE);
      EXPECT(dn_env_reset(noisy, NULL, 0) == DN_OK);
      EXPECT(dn_env_get_noise_state(noisy, noise, 2) == DN_EBUFSIZE);
      EXPECT(dn_env_get_noise_state(noisy, NULL, 3) == DN_EINVAL);
      EXPECT(dn_env_get_noise_state(noisy, noise, 3) == DN_OK);
      EXPECT(noise[0] >= 0 && noise[0] < 100 && noise[1] >= 0 && noise[1] <= 255);
      EXPECT(fabs(noise[2] - 0.06 * (noise[1] / 255.0 - 0.5)) < 1e-12);
    }
    dn_env_destroy(noisy);
  }

  /* The noiseless twin: equals the noiseless env's frame in the same state; its errors. */
  {
    dn_env *video = NULL, *plain = NULL;
    uint8_t *twin, *reference, *observed;
    size_t n = 64 * 64 * 3;
    int step;
    float a[2] = {0.6f, -0.3f};
    twin = malloc(n), reference = malloc(n), observed = malloc(n);
    EXPECT(dn_env_create(&video, "reacher_easy_video_background", 17) == DN_OK);
    EXPECT(dn_env_create(&plain, "reacher_easy", 17) == DN_OK);
    EXPECT(dn_env_render_noiseless(video, twin, n) == DN_ESTATE); /* before a reset */
    EXPECT(dn_env_render_noiseless(NULL, twin, n) == DN_EINVAL);
    EXPECT(dn_env_reset(video, observed, n) == DN_OK && dn_env_reset(plain, reference, n) == DN_OK);
    EXPECT(dn_env_render_noiseless(video, NULL, 0) == DN_EINVAL);
    EXPECT(dn_env_render_noiseless(video, twin, n - 1) == DN_EBUFSIZE);
    for (step = 0; step < 5; ++step) {
      EXPECT(dn_env_render_noiseless(video, twin, n) == DN_OK);
      EXPECT(memcmp(twin, reference, n) == 0);
      EXPECT(memcmp(twin, observed, n) != 0);
      EXPECT(dn_env_step(video, a, 2, observed, n, &result) == DN_OK);
      EXPECT(dn_env_step(plain, a, 2, reference, n, &result) == DN_OK);
    }
    dn_env_destroy(video);
    dn_env_destroy(plain);
    free(twin), free(reference), free(observed);
  }
  printf("%d passed, %d failed\n", passed, failed);
  return failed == 0 ? 0 : 1;
}
