/* denoise/analysis.h from C99: train a debug-preset run, then encode an episode's observations into
 * posterior x/y features, decode chosen features back into images, probe them, and plot the run. */
#define _XOPEN_SOURCE 700 /* mkdtemp */
#include <denoise/denoise.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../api/expect.h"

#define STEPS 60

int main(void) {
  char run_dir[] = "/tmp/denoise_c_analysis_XXXXXX";
  char path[256];
  dn_trainer_params params;
  dn_trainer* trainer = NULL;
  dn_agent* agent = NULL;
  dn_agent* tia = NULL;
  char tia_dir[300];
  dn_agent_info info = DN_AGENT_INFO_INIT;
  dn_env* env = NULL;
  dn_agent_state* state = NULL;
  dn_step_result r = DN_STEP_RESULT_INIT;
  dn_encode_params ep;
  dn_probe_params pp;
  dn_probe_result pr = DN_PROBE_RESULT_INIT;
  dn_plot_params plot;
  const char* runs[1];
  size_t frame, xd, yd, i;
  uint8_t *obs, *images, *images2, *images3;
  float *actions, *x, *y, *x2, *y2;
  double *states, r2[16];
  int t, differs;
  FILE* f;

  if (!mkdtemp(run_dir)) {
    perror("mkdtemp");
    return 1;
  }
  dn_trainer_params_init(&params);
  params.preset = "debug";
  params.env_id = "reacher_easy";
  params.run_dir = run_dir;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_OK);
  EXPECT(dn_trainer_run(trainer, 2000, NULL, NULL) == DN_OK);
  dn_trainer_destroy(trainer);
  /* the trainer plots its run at every test round */
  snprintf(path, sizeof path, "%s/plot.png", run_dir);
  f = fopen(path, "rb");
  EXPECT(f != NULL);
  if (f) fclose(f);

  EXPECT(dn_agent_load(&agent, run_dir) == DN_OK);
  if (!agent) return 1;
  EXPECT(dn_agent_get_info(agent, &info) == DN_OK);
  xd = (size_t)info.x_feature_dim;
  yd = (size_t)info.y_feature_dim;
  EXPECT(xd > 0 && yd > 0 && info.z_feature_dim == 0);
  frame = (size_t)info.obs_height * (size_t)info.obs_width * (size_t)info.obs_channels;

  /* record STEPS observations of the agent acting; actions row t = a_{t-1} */
  obs = (uint8_t*)calloc(STEPS, frame);
  actions = (float*)calloc(STEPS * 2, sizeof(float));
  states = (double*)calloc(STEPS * 8, sizeof(double));
  EXPECT(dn_env_create(&env, "reacher_easy", 5) == DN_OK);
  EXPECT(dn_agent_state_create(agent, 5, &state) == DN_OK);
  EXPECT(dn_env_reset(env, obs, frame) == DN_OK);
  EXPECT(dn_env_get_state(env, states, 8) == DN_OK);
  for (t = 1; t < STEPS; ++t) {
    EXPECT(dn_agent_act(agent, state, obs + (size_t)(t - 1) * frame, frame, DN_ACT_EXPLORE, actions + 2 * t, 2) == DN_OK);
    EXPECT(dn_env_step(env, actions + 2 * t, 2, obs + (size_t)t * frame, frame, &r) == DN_OK);
    EXPECT(dn_env_get_state(env, states + 8 * t, 8) == DN_OK);
  }

  x = (float*)malloc(STEPS * xd * sizeof(float));
  y = (float*)malloc(STEPS * yd * sizeof(float));
  x2 = (float*)malloc(STEPS * xd * sizeof(float));
  y2 = (float*)malloc(STEPS * yd * sizeof(float));
  dn_encode_params_init(&ep);
  EXPECT(ep.struct_size == sizeof ep && ep.seed == 0 && ep.posterior_mean == 0);
  ep.seed = 9;
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2, STEPS, &ep, x, STEPS * xd, y,
                                  STEPS * yd, NULL, 0) == DN_OK);
  /* deterministic for a seed; another seed draws other posterior samples */
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2, STEPS, &ep, x2, STEPS * xd, y2,
                                  STEPS * yd, NULL, 0) == DN_OK);
  EXPECT(memcmp(x, x2, STEPS * xd * sizeof(float)) == 0 && memcmp(y, y2, STEPS * yd * sizeof(float)) == 0);
  ep.seed = 10;
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2, STEPS, &ep, x2, STEPS * xd, NULL, 0,
                                  NULL, 0) == DN_OK);
  EXPECT(memcmp(x, x2, STEPS * xd * sizeof(float)) != 0);
  ep.posterior_mean = 1;
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2, STEPS, &ep, x2, STEPS * xd, y2,
                                  STEPS * yd, NULL, 0) == DN_OK);
  for (i = 0, differs = 0; i < STEPS * xd; ++i) differs += !isfinite(x2[i]);
  EXPECT(differs == 0);
  /* errors */
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2, STEPS, NULL, x, STEPS * xd - 1, NULL,
                                  0, NULL, 0) == DN_EBUFSIZE);
  EXPECT(strstr(dn_last_error(), "needed") != NULL);
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame - 1, actions, STEPS * 2, STEPS, NULL, x, STEPS * xd, NULL,
                                  0, NULL, 0) == DN_EBUFSIZE);
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2 - 1, STEPS, NULL, x, STEPS * xd, NULL,
                                  0, NULL, 0) == DN_EINVAL);
  EXPECT(dn_agent_encode_sequence(NULL, obs, STEPS * frame, actions, STEPS * 2, STEPS, NULL, x, STEPS * xd, NULL, 0,
                                  NULL, 0) == DN_EINVAL);
  ep.struct_size = 4;
  EXPECT(dn_agent_encode_sequence(agent, obs, STEPS * frame, actions, STEPS * 2, STEPS, &ep, x, STEPS * xd, NULL, 0,
                                  NULL, 0) == DN_EVERSION);

  /* decode: the full posterior, then x_t with y_0 (the signal); batches decode row by row */
  images = (uint8_t*)malloc(STEPS * frame);
  images2 = (uint8_t*)malloc(STEPS * frame);
  EXPECT(dn_agent_decode(agent, x, STEPS * xd, y, STEPS * yd, NULL, 0, STEPS, images, STEPS * frame) == DN_OK);
  EXPECT(dn_agent_decode(agent, x + 7 * xd, xd, y + 7 * yd, yd, NULL, 0, 1, images2, frame) == DN_OK);
  EXPECT(memcmp(images + 7 * frame, images2, frame) == 0);
  for (i = 0, differs = 0; i < frame; ++i) differs += images[i] != images[frame * (STEPS - 1) + i];
  EXPECT(differs > 0); /* the reconstruction follows the observations */
  for (t = 0; t < STEPS; ++t) memcpy(y2 + (size_t)t * yd, y, yd * sizeof(float));
  EXPECT(dn_agent_decode(agent, x, STEPS * xd, y2, STEPS * yd, NULL, 0, STEPS, images2, STEPS * frame) == DN_OK);
  EXPECT(memcmp(images, images2, frame) == 0); /* step 0 is the same posterior */
  /* decode views: Denoised MDP's "signal" view is Dec(x_t, y_0), as just decoded into images2 */
  EXPECT(dn_agent_feature_group_count(agent) == 2);
  EXPECT(strcmp(dn_agent_feature_group_name(agent, 0), "x") == 0 && strcmp(dn_agent_feature_group_name(agent, 1), "y") == 0);
  EXPECT(dn_agent_feature_group_name(agent, 2) == NULL && dn_agent_feature_group_name(agent, -1) == NULL);
  EXPECT(dn_agent_decode_view_count(agent) == 2);
  EXPECT(strcmp(dn_agent_decode_view_name(agent, 0), "signal") == 0 && strcmp(dn_agent_decode_view_name(agent, 1), "noise") == 0);
  EXPECT(strcmp(dn_agent_decode_view_label(agent, 0), "signal x_t, y_0") == 0);
  EXPECT(strcmp(dn_agent_decode_view_label(agent, 1), "noise x_0, y_t") == 0);
  EXPECT(dn_agent_decode_view_name(agent, 2) == NULL && dn_agent_decode_view_count(NULL) == 0);
  images3 = (uint8_t*)malloc(STEPS * frame);
  EXPECT(dn_agent_decode_view(agent, 0, x, STEPS * xd, y, STEPS * yd, NULL, 0, STEPS, images3, STEPS * frame) == DN_OK);
  EXPECT(memcmp(images3, images2, STEPS * frame) == 0);
  EXPECT(dn_agent_decode_view(agent, 2, x, STEPS * xd, y, STEPS * yd, NULL, 0, STEPS, images3, STEPS * frame) == DN_EINVAL);
  EXPECT(strstr(dn_last_error(), "view") != NULL);
  EXPECT(dn_agent_decode_view(agent, 1, x, STEPS * xd, NULL, 0, NULL, 0, STEPS, images3, STEPS * frame) == DN_EINVAL);
  EXPECT(dn_agent_decode(agent, x, STEPS * xd, NULL, 0, NULL, 0, 1, images, frame) == DN_EINVAL);
  EXPECT(dn_agent_decode(agent, x, STEPS * xd, y, STEPS * yd, NULL, 0, 2, images, frame) == DN_EBUFSIZE);
  EXPECT(dn_agent_decode(agent, x, STEPS * xd, y, STEPS * yd, NULL, 0, 0, images, frame) == DN_EINVAL);

  /* probe x against the true state (too few rows for a meaningful number: only the call is tested) */
  dn_probe_params_init(&pp);
  EXPECT(pp.struct_size == sizeof pp && pp.split == NULL && pp.lambdas == NULL);
  EXPECT(dn_probe_ridge(x, STEPS, xd, states, 8, &pp, &pr, r2, 16) == DN_OK);
  EXPECT(pr.train_rows == 36 && pr.validation_rows == 12 && pr.test_rows == 12);
  EXPECT(pr.dims_used <= 8 && pr.lambda > 0);
  EXPECT(dn_probe_ridge(x, STEPS, xd, states, 8, NULL, &pr, r2, 7) == DN_EBUFSIZE);
  pr.struct_size = 0;
  EXPECT(dn_probe_ridge(x, STEPS, xd, states, 8, NULL, &pr, NULL, 0) == DN_EVERSION);

  /* plot */
  dn_plot_params_init(&plot);
  EXPECT(plot.width == 1200 && plot.height == 800 && plot.labels == NULL);
  runs[0] = run_dir;
  snprintf(path, sizeof path, "%s/curves.png", run_dir);
  EXPECT(dn_plot_runs(runs, 1, path, &plot) == DN_OK);
  f = fopen(path, "rb");
  EXPECT(f != NULL);
  if (f) fclose(f);
  runs[0] = "/nonexistent/run";
  EXPECT(dn_plot_runs(runs, 1, path, NULL) == DN_ENOTFOUND);
  EXPECT(dn_plot_runs(runs, 0, path, NULL) == DN_EINVAL);

  /* TIA: task and distractor groups; views task stream, distractor stream, mask (gray), distractor-only */
  dn_agent_destroy(tia);
  snprintf(tia_dir, sizeof tia_dir, "%s/tia", run_dir);
  dn_trainer_params_init(&params);
  params.preset = "debug";
  params.model = "tia";
  params.env_id = "reacher_easy";
  params.run_dir = tia_dir;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_OK);
  EXPECT(dn_trainer_run(trainer, 1000, NULL, NULL) == DN_OK);
  dn_trainer_destroy(trainer);
  EXPECT(dn_agent_load(&tia, tia_dir) == DN_OK);
  if (tia) {
    EXPECT(strcmp(dn_agent_feature_group_name(tia, 0), "task") == 0);
    EXPECT(strcmp(dn_agent_feature_group_name(tia, 1), "distractor") == 0);
    EXPECT(dn_agent_decode_view_count(tia) == 4);
    EXPECT(strcmp(dn_agent_decode_view_name(tia, 2), "mask") == 0);
    EXPECT(strcmp(dn_agent_decode_view_name(tia, 3), "noise_only") == 0);
    EXPECT(dn_agent_get_info(tia, &info) == DN_OK);
    EXPECT((size_t)info.x_feature_dim == xd && (size_t)info.y_feature_dim > 0);
    yd = (size_t)info.y_feature_dim;
    EXPECT(dn_agent_encode_sequence(tia, obs, STEPS * frame, actions, STEPS * 2, STEPS, NULL, x, STEPS * xd, y2,
                                    STEPS * yd, NULL, 0) == DN_OK);
    EXPECT(dn_agent_decode(tia, x, STEPS * xd, y2, STEPS * yd, NULL, 0, STEPS, images, STEPS * frame) == DN_OK);
    EXPECT(dn_agent_decode_view(tia, 2, x, STEPS * xd, y2, STEPS * yd, NULL, 0, STEPS, images2, STEPS * frame) == DN_OK);
    for (i = 0, differs = 0; i < STEPS * frame; i += 3) differs += images2[i] != images2[i + 1] || images2[i] != images2[i + 2];
    EXPECT(differs == 0); /* the mask is gray */
    EXPECT(dn_agent_decode_view(tia, 0, x, STEPS * xd, y2, STEPS * yd, NULL, 0, STEPS, images3, STEPS * frame) == DN_OK);
    EXPECT(memcmp(images3, images, STEPS * frame) != 0); /* the task stream is not the composed image */
  }

  dn_agent_state_destroy(state);
  dn_env_destroy(env);
  dn_agent_destroy(agent);
  dn_agent_destroy(tia);
  free(obs);
  free(actions);
  free(states);
  free(x);
  free(y);
  free(x2);
  free(y2);
  free(images);
  free(images2);
  free(images3);
  snprintf(path, sizeof path, "rm -rf '%s'", run_dir);
  if (system(path) != 0) fprintf(stderr, "could not remove %s\n", run_dir);
  printf("%d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}
