/* Bad input through the C ABI, tried systematically (issue 25, item 5): a table of calls over every
 * exported function that takes input, each with NULL for a required pointer, a zero or too-small size, a
 * bad struct_size, NaN or infinity in a float input, an out-of-range index or mode, or an edge-case env id
 * (empty, 64 KB long, not UTF-8). Each row names the status the header documents and a part of the message
 * that must name the problem; none may crash or leave its output handle set. The functions that return no
 * status are checked for their documented value (0, NULL, NaN, the fallback) on NULL and out-of-range input.
 * Usage: c_bad_input_test RUN (a trained run directory: the example_run fixture's) */
#include <denoise/denoise.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "expect.h"

enum { OBS = 64 * 64 * 3 };
static dn_env* env;
static dn_agent* agent;
static dn_agent_state* state;
static dn_trainer* trainer;
static const char* run_dir;
static uint8_t obs[OBS], images[4 * OBS];
static float action[2] = {0.1f, -0.2f}, nan_action[2], inf_action[2], features[4096];
static double doubles[4096], targets[4096];
static char long_id[65536];
static const char bad_utf8[] = {(char)0xff, (char)0xfe, 'r', 'e', (char)0xc3, 0};
static dn_env* out_env;
static dn_agent* out_agent;
static dn_agent_state* out_state;
static dn_trainer* out_trainer;

static int32_t no_row(const dn_bench_row* row, void* user) {
  (void)row, (void)user;
  return 0;
}

/* ---- env ---- */
static dn_status env_create_out_null(void) { return dn_env_create(NULL, "reacher_easy", 1); }
static dn_status env_create_id_null(void) { return dn_env_create(&out_env, NULL, 1); }
static dn_status env_create_id_empty(void) { return dn_env_create(&out_env, "", 1); }
static dn_status env_create_id_long(void) { return dn_env_create(&out_env, long_id, 1); }
static dn_status env_create_id_utf8(void) { return dn_env_create(&out_env, bad_utf8, 1); }
static dn_status env_params_size_zero(void) {
  dn_env_params p;
  dn_env_params_init(&p);
  p.struct_size = 0;
  return dn_env_create_with_params(&out_env, "reacher_easy", 1, &p);
}
static dn_status env_params_frames_zero(void) {
  dn_env_params p;
  dn_env_params_init(&p);
  p.video_frames = 0;
  return dn_env_create_with_params(&out_env, "reacher_easy_video_background", 1, &p);
}
static dn_status env_params_repeat_negative(void) {
  dn_env_params p;
  dn_env_params_init(&p);
  p.action_repeat = -3;
  return dn_env_create_with_params(&out_env, "reacher_easy", 1, &p);
}
static dn_status env_params_video_dir_missing(void) {
  dn_env_params p;
  dn_env_params_init(&p);
  p.video_dir = "/nonexistent/videos";
  return dn_env_create_with_params(&out_env, "reacher_easy_video_background", 1, &p);
}
static dn_status env_info_env_null(void) {
  dn_env_info i = DN_ENV_INFO_INIT;
  return dn_env_get_info(NULL, &i);
}
static dn_status env_info_out_null(void) { return dn_env_get_info(env, NULL); }
static dn_status env_info_size_zero(void) {
  dn_env_info i = DN_ENV_INFO_INIT;
  i.struct_size = 0;
  return dn_env_get_info(env, &i);
}
static dn_status env_reset_env_null(void) { return dn_env_reset(NULL, obs, OBS); }
static dn_status env_reset_obs_small(void) { return dn_env_reset(env, obs, OBS - 1); }
static dn_status env_reset_obs_null_size(void) { return dn_env_reset(env, NULL, OBS); }
static dn_status env_step_env_null(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(NULL, action, 2, obs, OBS, &r);
}
static dn_status env_step_action_null(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(env, NULL, 2, obs, OBS, &r);
}
static dn_status env_step_action_nan(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(env, nan_action, 2, obs, OBS, &r);
}
static dn_status env_step_action_inf(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(env, inf_action, 2, obs, OBS, &r);
}
static dn_status env_step_dim_zero(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(env, action, 0, obs, OBS, &r);
}
static dn_status env_step_dim_huge(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(env, action, SIZE_MAX, obs, OBS, &r);
}
static dn_status env_step_obs_small(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  return dn_env_step(env, action, 2, obs, 1, &r);
}
static dn_status env_step_out_null(void) { return dn_env_step(env, action, 2, obs, OBS, NULL); }
static dn_status env_step_result_size(void) {
  dn_step_result r = DN_STEP_RESULT_INIT;
  r.struct_size = 7;
  return dn_env_step(env, action, 2, obs, OBS, &r);
}
static dn_status env_noiseless_env_null(void) { return dn_env_render_noiseless(NULL, obs, OBS); }
static dn_status env_noiseless_obs_null(void) { return dn_env_render_noiseless(env, NULL, OBS); }
static dn_status env_noiseless_obs_small(void) { return dn_env_render_noiseless(env, obs, 10); }
static dn_status env_state_env_null(void) { return dn_env_get_state(NULL, doubles, 8); }
static dn_status env_state_out_null(void) { return dn_env_get_state(env, NULL, 8); }
static dn_status env_state_small(void) { return dn_env_get_state(env, doubles, 7); }
static dn_status env_noise_state_env_null(void) { return dn_env_get_noise_state(NULL, doubles, 8); }

/* ---- trainer ---- */
static dn_trainer_params trainer_params(void) {
  dn_trainer_params p;
  dn_trainer_params_init(&p);
  p.preset = "debug";
  p.env_id = "reacher_easy";
  return p;
}
static dn_status trainer_out_null(void) {
  dn_trainer_params p = trainer_params();
  return dn_trainer_create(NULL, &p);
}
static dn_status trainer_size_zero(void) {
  dn_trainer_params p = trainer_params();
  p.struct_size = 0;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_preset_bad(void) {
  dn_trainer_params p = trainer_params();
  p.preset = "nope";
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_model_bad(void) {
  dn_trainer_params p = trainer_params();
  p.model = "planet";
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_env_empty(void) {
  dn_trainer_params p = trainer_params();
  p.env_id = "";
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_env_long(void) {
  dn_trainer_params p = trainer_params();
  p.env_id = long_id;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_env_utf8(void) {
  dn_trainer_params p = trainer_params();
  p.env_id = bad_utf8;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_threads_zero(void) {
  dn_trainer_params p = trainer_params();
  p.threads = 0;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_settings_null(void) {
  dn_trainer_params p = trainer_params();
  p.settings_count = 1;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_setting_unknown(void) {
  const char* s[] = {"model.no_such_key=1"};
  dn_trainer_params p = trainer_params();
  p.settings = s, p.settings_count = 1;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_setting_nan(void) {
  const char* s[] = {"model.lr=nan"};
  dn_trainer_params p = trainer_params();
  p.settings = s, p.settings_count = 1;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_setting_inf(void) {
  const char* s[] = {"model.kl.beta_y=inf"};
  dn_trainer_params p = trainer_params();
  p.settings = s, p.settings_count = 1;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_setting_no_equals(void) {
  const char* s[] = {"train.batch_size"};
  dn_trainer_params p = trainer_params();
  p.settings = s, p.settings_count = 1;
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_config_missing(void) {
  dn_trainer_params p = trainer_params();
  p.config_file = "/nonexistent/config.toml";
  return dn_trainer_create(&out_trainer, &p);
}
static dn_status trainer_run_null(void) { return dn_trainer_run(NULL, 10, NULL, NULL); }
static dn_status trainer_eval_null(void) { return dn_trainer_evaluate(NULL, 1, 1, doubles, 1); }
static dn_status trainer_eval_zero(void) { return dn_trainer_evaluate(trainer, 0, 1, doubles, 1); }
static dn_status trainer_eval_small(void) { return dn_trainer_evaluate(trainer, 3, 1, doubles, 2); }
static dn_status trainer_eval_returns_null(void) { return dn_trainer_evaluate(trainer, 1, 1, NULL, 1); }
static dn_status trainer_save_no_dir(void) { return dn_trainer_save(trainer); }
static dn_status trainer_save_null(void) { return dn_trainer_save(NULL); }
static dn_status trainer_toml_null(void) { return dn_trainer_config_toml(NULL, NULL, 0, NULL); }
static dn_status trainer_toml_small(void) {
  char b[4];
  return dn_trainer_config_toml(trainer, b, sizeof b, NULL);
}

/* ---- agent ---- */
static dn_status agent_load_out_null(void) { return dn_agent_load(NULL, run_dir); }
static dn_status agent_load_path_null(void) { return dn_agent_load(&out_agent, NULL); }
static dn_status agent_load_missing(void) { return dn_agent_load(&out_agent, "/nonexistent/run"); }
static dn_status agent_load_empty(void) { return dn_agent_load(&out_agent, ""); }
static dn_status agent_load_utf8(void) { return dn_agent_load(&out_agent, bad_utf8); }
static dn_status agent_info_null(void) {
  dn_agent_info i = DN_AGENT_INFO_INIT;
  return dn_agent_get_info(NULL, &i);
}
static dn_status agent_info_out_null(void) { return dn_agent_get_info(agent, NULL); }
static dn_status agent_info_size(void) {
  dn_agent_info i = DN_AGENT_INFO_INIT;
  i.struct_size = 12;
  return dn_agent_get_info(agent, &i);
}
static dn_status state_create_null(void) { return dn_agent_state_create(NULL, 1, &out_state); }
static dn_status state_create_out_null(void) { return dn_agent_state_create(agent, 1, NULL); }
static dn_status state_reset_null(void) { return dn_agent_state_reset(NULL); }
static dn_status act_agent_null(void) { return dn_agent_act(NULL, state, obs, OBS, DN_ACT_MEAN, features, 2); }
static dn_status act_state_null(void) { return dn_agent_act(agent, NULL, obs, OBS, DN_ACT_MEAN, features, 2); }
static dn_status act_obs_null(void) { return dn_agent_act(agent, state, NULL, OBS, DN_ACT_MEAN, features, 2); }
static dn_status act_obs_small(void) { return dn_agent_act(agent, state, obs, OBS - 3, DN_ACT_MEAN, features, 2); }
static dn_status act_mode_bad(void) { return dn_agent_act(agent, state, obs, OBS, 99, features, 2); }
static dn_status act_action_null(void) { return dn_agent_act(agent, state, obs, OBS, DN_ACT_MEAN, NULL, 2); }
static dn_status act_action_small(void) { return dn_agent_act(agent, state, obs, OBS, DN_ACT_MEAN, features, 1); }
static dn_status act_state_pixel_agent(void) {
  return dn_agent_act_state(agent, state, doubles, 8, DN_ACT_MEAN, features, 2);
}
static dn_status features_null(void) { return dn_agent_state_features(NULL, DN_LATENT_X, features, 4096); }
static dn_status features_part_bad(void) { return dn_agent_state_features(state, 7, features, 4096); }
static dn_status features_small(void) { return dn_agent_state_features(state, DN_LATENT_X, features, 1); }
static dn_status features_out_null(void) { return dn_agent_state_features(state, DN_LATENT_X, NULL, 4096); }
static dn_status evaluate_null(void) { return dn_agent_evaluate(NULL, NULL, doubles, 10, NULL, 0); }
static dn_status evaluate_zero(void) {
  dn_eval_params p;
  dn_eval_params_init(&p);
  p.episodes = 0;
  return dn_agent_evaluate(agent, &p, doubles, 10, NULL, 0);
}
static dn_status evaluate_small(void) { return dn_agent_evaluate(agent, NULL, doubles, 3, NULL, 0); }
static dn_status evaluate_returns_null(void) { return dn_agent_evaluate(agent, NULL, NULL, 10, NULL, 0); }
static dn_status evaluate_size(void) {
  dn_eval_params p;
  dn_eval_params_init(&p);
  p.struct_size = 3;
  return dn_agent_evaluate(agent, &p, doubles, 10, NULL, 0);
}
static dn_status evaluate_random_null(void) {
  dn_eval_params p;
  dn_eval_params_init(&p);
  p.episodes = 1, p.random_baseline = 1;
  return dn_agent_evaluate(agent, &p, doubles, 1, NULL, 0);
}
static dn_status evaluate_episodes_huge(void) {
  dn_eval_params p;
  dn_eval_params_init(&p);
  p.episodes = INT32_MAX;
  return dn_agent_evaluate(agent, &p, doubles, 10, NULL, 0);
}
static dn_status encode_null(void) {
  return dn_agent_encode_sequence(NULL, obs, OBS, action, 1, 1, NULL, features, 4096, NULL, 0, NULL, 0);
}
static dn_status encode_steps_zero(void) {
  return dn_agent_encode_sequence(agent, obs, OBS, action, 0, 0, NULL, features, 4096, NULL, 0, NULL, 0);
}
static dn_status encode_obs_small(void) {
  return dn_agent_encode_sequence(agent, obs, OBS, action, 2, 2, NULL, features, 4096, NULL, 0, NULL, 0);
}
static dn_status encode_obs_null(void) {
  return dn_agent_encode_sequence(agent, NULL, OBS, action, 1, 1, NULL, features, 4096, NULL, 0, NULL, 0);
}
static dn_status encode_x_small(void) {
  return dn_agent_encode_sequence(agent, obs, OBS, action, 2, 1, NULL, features, 1, NULL, 0, NULL, 0);
}
static dn_status encode_steps_huge(void) {
  return dn_agent_encode_sequence(agent, obs, OBS, action, 1, SIZE_MAX / 2, NULL, features, 4096, NULL, 0, NULL, 0);
}
static dn_status decode_null(void) { return dn_agent_decode(NULL, features, 4096, NULL, 0, NULL, 0, 1, images, OBS); }
static dn_status decode_count_zero(void) {
  return dn_agent_decode(agent, features, 4096, features, 4096, NULL, 0, 0, images, OBS);
}
static dn_status decode_images_small(void) {
  return dn_agent_decode(agent, features, 4096, features, 4096, NULL, 0, 1, images, OBS - 1);
}
static dn_status decode_x_null(void) { return dn_agent_decode(agent, NULL, 0, features, 4096, NULL, 0, 1, images, OBS); }
static dn_status decode_x_small(void) {
  return dn_agent_decode(agent, features, 1, features, 4096, NULL, 0, 1, images, OBS);
}
static dn_status decode_view_bad(void) {
  return dn_agent_decode_view(agent, 99, features, 4096, features, 4096, NULL, 0, 1, images, OBS);
}
static dn_status decode_view_negative(void) {
  return dn_agent_decode_view(agent, -1, features, 4096, features, 4096, NULL, 0, 1, images, OBS);
}

/* ---- probe, plot ---- */
static dn_status probe_features_null(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  return dn_probe_ridge(NULL, 100, 4, targets, 2, NULL, &r, NULL, 0);
}
static dn_status probe_targets_null(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  return dn_probe_ridge(features, 100, 4, NULL, 2, NULL, &r, NULL, 0);
}
static dn_status probe_out_null(void) { return dn_probe_ridge(features, 100, 4, targets, 2, NULL, NULL, NULL, 0); }
static dn_status probe_rows_zero(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  return dn_probe_ridge(features, 0, 4, targets, 2, NULL, &r, NULL, 0);
}
static dn_status probe_rows_huge(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  return dn_probe_ridge(features, SIZE_MAX / 8, 4, targets, 2, NULL, &r, NULL, 0);
}
static dn_status probe_features_nan(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  dn_status s;
  features[5] = NAN;
  s = dn_probe_ridge(features, 100, 4, targets, 2, NULL, &r, NULL, 0);
  features[5] = 0.5f;
  return s;
}
static dn_status probe_targets_inf(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  dn_status s;
  targets[7] = INFINITY;
  s = dn_probe_ridge(features, 100, 4, targets, 2, NULL, &r, NULL, 0);
  targets[7] = 0.25;
  return s;
}
static dn_status probe_r2_small(void) {
  dn_probe_result r = {sizeof(dn_probe_result), 0, 0, 0, 0, 0, 0};
  return dn_probe_ridge(features, 100, 4, targets, 2, NULL, &r, doubles, 1);
}
static dn_status plot_runs_null(void) { return dn_plot_runs(NULL, 1, "/tmp/x.png", NULL); }
static dn_status plot_runs_zero(void) {
  const char* r[] = {run_dir};
  return dn_plot_runs(r, 0, "/tmp/x.png", NULL);
}
static dn_status plot_runs_out_null(void) {
  const char* r[] = {run_dir};
  return dn_plot_runs(r, 1, NULL, NULL);
}
static dn_status plot_runs_missing(void) {
  const char* r[] = {"/nonexistent/run"};
  return dn_plot_runs(r, 1, "/tmp/dn_bad_input_plot.png", NULL);
}
static dn_status plot_curves_null(void) { return dn_plot_curves(NULL, 1, "t", "x", 0, "/tmp/x.png", NULL); }
static dn_status plot_curves_zero(void) {
  dn_plot_curve c = DN_PLOT_CURVE_INIT;
  return dn_plot_curves(&c, 0, "t", "x", 0, "/tmp/x.png", NULL);
}
static dn_status plot_curves_size(void) {
  dn_plot_curve c = DN_PLOT_CURVE_INIT;
  c.struct_size = 0;
  return dn_plot_curves(&c, 1, "t", "x", 0, "/tmp/x.png", NULL);
}

/* ---- bench, regress ---- */
static dn_status bench_nn_fn_null(void) { return dn_bench_nn_run(NULL, NULL, NULL); }
static dn_status bench_nn_threads_zero(void) {
  dn_bench_nn_params p;
  dn_bench_nn_params_init(&p);
  p.threads = 0;
  return dn_bench_nn_run(&p, no_row, NULL);
}
static dn_status bench_train_fn_null(void) { return dn_bench_train_run(NULL, NULL, NULL); }
static dn_status bench_train_case_path_null(void) { return dn_bench_train_write_case(NULL, NULL); }
static dn_status bench_train_size(void) {
  dn_bench_train_params p;
  dn_bench_train_params_init(&p);
  p.struct_size = 1;
  return dn_bench_train_run(&p, no_row, NULL);
}
static dn_status regress_points_null(void) {
  size_t n;
  return dn_regress_curve_points(NULL, &n);
}
static dn_status regress_points_out_null(void) {
  dn_regress_params p;
  dn_regress_params_init(&p);
  return dn_regress_curve_points(&p, NULL);
}
static dn_status regress_out_null(void) {
  dn_regress_params p;
  dn_regress_params_init(&p);
  p.env_id = "reacher_easy";
  return dn_regress_run(&p, NULL, NULL, NULL, NULL, NULL, NULL, 0, NULL, 0);
}
static dn_status regress_env_bad(void) {
  dn_regress_params p;
  dn_regress_result r;
  dn_regress_params_init(&p);
  memset(&r, 0, sizeof r);
  r.struct_size = sizeof r;
  p.env_id = bad_utf8;
  p.scratch = 1;
  return dn_regress_run(&p, NULL, NULL, &r, NULL, NULL, NULL, 0, NULL, 0);
}

typedef struct {
  const char* name;
  dn_status (*call)(void);
  dn_status expected;
  const char* needle; /* a part of dn_last_error() that names the problem */
} bad_call;

#define ROW(f, status, needle) {#f, f, status, needle}
static const bad_call table[] = {
    ROW(env_create_out_null, DN_EINVAL, "out"),
    ROW(env_create_id_null, DN_EINVAL, "env_id"),
    ROW(env_create_id_empty, DN_ENOTFOUND, "env"),
    ROW(env_create_id_long, DN_ENOTFOUND, "env"),
    ROW(env_create_id_utf8, DN_ENOTFOUND, "env"),
    ROW(env_params_size_zero, DN_EVERSION, "dn_env_params.struct_size"),
    ROW(env_params_frames_zero, DN_EINVAL, "video_frames"),
    ROW(env_params_repeat_negative, DN_EINVAL, "action_repeat"),
    ROW(env_params_video_dir_missing, DN_ENOTFOUND, "/nonexistent/videos"),
    ROW(env_info_env_null, DN_EINVAL, "env"),
    ROW(env_info_out_null, DN_EINVAL, "out"),
    ROW(env_info_size_zero, DN_EVERSION, "dn_env_info.struct_size"),
    ROW(env_reset_env_null, DN_EINVAL, "env"),
    ROW(env_reset_obs_small, DN_EBUFSIZE, "obs"),
    ROW(env_reset_obs_null_size, DN_EINVAL, "obs"),
    ROW(env_step_env_null, DN_EINVAL, "env"),
    ROW(env_step_action_null, DN_EINVAL, "action"),
    ROW(env_step_action_nan, DN_EINVAL, "action"),
    ROW(env_step_action_inf, DN_EINVAL, "action"),
    ROW(env_step_dim_zero, DN_EINVAL, "action"),
    ROW(env_step_dim_huge, DN_EINVAL, "action"),
    ROW(env_step_obs_small, DN_EBUFSIZE, "obs"),
    ROW(env_step_out_null, DN_EINVAL, "out"),
    ROW(env_step_result_size, DN_EVERSION, "dn_step_result.struct_size"),
    ROW(env_noiseless_env_null, DN_EINVAL, "env"),
    ROW(env_noiseless_obs_null, DN_EINVAL, "obs"),
    ROW(env_noiseless_obs_small, DN_EBUFSIZE, "obs"),
    ROW(env_state_env_null, DN_EINVAL, "env"),
    ROW(env_state_out_null, DN_EINVAL, "state buffer"),
    ROW(env_state_small, DN_EBUFSIZE, "8"),
    ROW(env_noise_state_env_null, DN_EINVAL, "env"),
    ROW(trainer_out_null, DN_EINVAL, "out"),
    ROW(trainer_size_zero, DN_EVERSION, "dn_trainer_params.struct_size"),
    ROW(trainer_preset_bad, DN_EINVAL, "nope"),
    ROW(trainer_model_bad, DN_EINVAL, "planet"),
    ROW(trainer_env_empty, DN_ENOTFOUND, "env"),
    ROW(trainer_env_long, DN_ENOTFOUND, "env"),
    ROW(trainer_env_utf8, DN_ENOTFOUND, "env"),
    ROW(trainer_threads_zero, DN_EINVAL, "threads"),
    ROW(trainer_settings_null, DN_EINVAL, "settings"),
    ROW(trainer_setting_unknown, DN_EINVAL, "model.no_such_key"),
    ROW(trainer_setting_nan, DN_EINVAL, "model.lr"),
    ROW(trainer_setting_inf, DN_EINVAL, "model.kl.beta_y"),
    ROW(trainer_setting_no_equals, DN_EINVAL, "train.batch_size"),
    ROW(trainer_config_missing, DN_ENOTFOUND, "/nonexistent/config.toml"),
    ROW(trainer_run_null, DN_EINVAL, "trainer"),
    ROW(trainer_eval_null, DN_EINVAL, "trainer"),
    ROW(trainer_eval_zero, DN_EINVAL, "episodes"),
    ROW(trainer_eval_small, DN_EBUFSIZE, "returns"),
    ROW(trainer_eval_returns_null, DN_EINVAL, "returns"),
    ROW(trainer_save_no_dir, DN_ESTATE, "run directory"),
    ROW(trainer_save_null, DN_EINVAL, "trainer"),
    ROW(trainer_toml_null, DN_EINVAL, "trainer"),
    ROW(trainer_toml_small, DN_EBUFSIZE, "bytes"),
    ROW(agent_load_out_null, DN_EINVAL, "out"),
    ROW(agent_load_path_null, DN_EINVAL, "run_or_checkpoint"),
    ROW(agent_load_missing, DN_ENOTFOUND, "/nonexistent/run"),
    ROW(agent_load_empty, DN_ENOTFOUND, ""),
    ROW(agent_load_utf8, DN_ENOTFOUND, "re"),
    ROW(agent_info_null, DN_EINVAL, "agent"),
    ROW(agent_info_out_null, DN_EINVAL, "out"),
    ROW(agent_info_size, DN_EVERSION, "dn_agent_info.struct_size"),
    ROW(state_create_null, DN_EINVAL, "agent"),
    ROW(state_create_out_null, DN_EINVAL, "out"),
    ROW(state_reset_null, DN_EINVAL, "state"),
    ROW(act_agent_null, DN_EINVAL, "agent"),
    ROW(act_state_null, DN_EINVAL, "state"),
    ROW(act_obs_null, DN_EINVAL, "obs"),
    ROW(act_obs_small, DN_EBUFSIZE, "obs"),
    ROW(act_mode_bad, DN_EINVAL, "mode"),
    ROW(act_action_null, DN_EINVAL, "action"),
    ROW(act_action_small, DN_EINVAL, "action_dim"),
    ROW(act_state_pixel_agent, DN_EINVAL, "state"),
    ROW(features_null, DN_EINVAL, "state"),
    ROW(features_part_bad, DN_EINVAL, "part"),
    ROW(features_small, DN_EBUFSIZE, "features need"),
    ROW(features_out_null, DN_EINVAL, "out"),
    ROW(evaluate_null, DN_EINVAL, "agent"),
    ROW(evaluate_zero, DN_EINVAL, "episodes"),
    ROW(evaluate_small, DN_EBUFSIZE, "returns"),
    ROW(evaluate_returns_null, DN_EINVAL, "returns"),
    ROW(evaluate_size, DN_EVERSION, "dn_eval_params.struct_size"),
    ROW(evaluate_random_null, DN_EINVAL, "random_returns"),
    ROW(evaluate_episodes_huge, DN_EBUFSIZE, "returns"),
    ROW(encode_null, DN_EINVAL, "agent"),
    ROW(encode_steps_zero, DN_EINVAL, "steps"),
    ROW(encode_obs_small, DN_EBUFSIZE, "obs"),
    ROW(encode_obs_null, DN_EINVAL, "obs"),
    ROW(encode_x_small, DN_EBUFSIZE, "x"),
    ROW(encode_steps_huge, DN_EBUFSIZE, "obs"),
    ROW(decode_null, DN_EINVAL, "agent"),
    ROW(decode_count_zero, DN_EINVAL, "count"),
    ROW(decode_images_small, DN_EBUFSIZE, "images"),
    ROW(decode_x_null, DN_EINVAL, "x"),
    ROW(decode_x_small, DN_EBUFSIZE, "x"),
    ROW(decode_view_bad, DN_EINVAL, "view"),
    ROW(decode_view_negative, DN_EINVAL, "view"),
    ROW(probe_features_null, DN_EINVAL, "features"),
    ROW(probe_targets_null, DN_EINVAL, "targets"),
    ROW(probe_out_null, DN_EINVAL, "out"),
    ROW(probe_rows_zero, DN_EINVAL, "rows"),
    ROW(probe_rows_huge, DN_EINVAL, "exceeds the address space"),
    ROW(probe_features_nan, DN_EINVAL, "NaN"),
    ROW(probe_targets_inf, DN_EINVAL, "infinity"),
    ROW(probe_r2_small, DN_EBUFSIZE, "r2"),
    ROW(plot_runs_null, DN_EINVAL, "run_dirs"),
    ROW(plot_runs_zero, DN_EINVAL, "run_count"),
    ROW(plot_runs_out_null, DN_EINVAL, "out_png"),
    ROW(plot_runs_missing, DN_ENOTFOUND, "/nonexistent/run"),
    ROW(plot_curves_null, DN_EINVAL, "curves"),
    ROW(plot_curves_zero, DN_EINVAL, "curve_count"),
    ROW(plot_curves_size, DN_EVERSION, "dn_plot_curve.struct_size"),
    ROW(bench_nn_fn_null, DN_EINVAL, "on_row"),
    ROW(bench_nn_threads_zero, DN_EINVAL, "threads"),
    ROW(bench_train_fn_null, DN_EINVAL, "on_row"),
    ROW(bench_train_case_path_null, DN_EINVAL, "path"),
    ROW(bench_train_size, DN_EVERSION, "dn_bench_train_params.struct_size"),
    ROW(regress_points_null, DN_EINVAL, "params"),
    ROW(regress_points_out_null, DN_EINVAL, "points"),
    ROW(regress_out_null, DN_EINVAL, "out"),
    ROW(regress_env_bad, DN_ENOTFOUND, "env"),
};

int main(int argc, char** argv) {
  size_t k, tried = 0;
  dn_trainer_params tp;
  if (argc != 2) {
    fprintf(stderr, "usage: %s RUN\n", argv[0]);
    return 2;
  }
  run_dir = argv[1];
  memset(long_id, 'a', sizeof long_id - 1);
  nan_action[0] = 0.0f, nan_action[1] = NAN;
  inf_action[0] = -INFINITY, inf_action[1] = 0.0f;
  for (k = 0; k < 4096; ++k) features[k] = (float)((k * 37) % 101) / 101.0f, targets[k] = (double)((k * 11) % 13) / 13.0;
  tp = trainer_params();
  EXPECT(dn_env_create(&env, "reacher_easy", 1) == DN_OK);
  EXPECT(dn_env_reset(env, obs, OBS) == DN_OK);
  EXPECT(dn_agent_load(&agent, run_dir) == DN_OK);
  EXPECT(dn_agent_state_create(agent, 1, &state) == DN_OK);
  EXPECT(dn_trainer_create(&trainer, &tp) == DN_OK);
  if (!env || !agent || !state || !trainer) return 1;

  for (k = 0; k < sizeof table / sizeof table[0]; ++k) {
    const bad_call* c = &table[k];
    dn_status got;
    out_env = (dn_env*)&passed, out_agent = (dn_agent*)&passed, out_trainer = (dn_trainer*)&passed;
    out_state = (dn_agent_state*)&passed;
    got = c->call();
    ++tried;
    if (got != c->expected || !contains(dn_last_error(), c->needle))
      printf("%s: got %s (\"%s\"), want %s naming \"%s\"\n", c->name, dn_status_string(got), dn_last_error(),
             dn_status_string(c->expected), c->needle);
    EXPECT(got == c->expected);
    EXPECT(contains(dn_last_error(), c->needle));
    /* A failed create leaves its output NULL, never half-made (the rows that reach the handle). */
    if (out_env != (dn_env*)&passed) EXPECT(out_env == NULL);
    if (out_agent != (dn_agent*)&passed) EXPECT(out_agent == NULL);
    if (out_trainer != (dn_trainer*)&passed) EXPECT(out_trainer == NULL);
  }
  /* The calls without a status: their documented values on NULL and out-of-range input. */
  EXPECT(dn_env_id(dn_env_count()) == NULL && dn_env_id(SIZE_MAX) == NULL);
  EXPECT(dn_env_noise_state_name(NULL, 0) == NULL && dn_env_noise_state_name(env, 1000) == NULL);
  EXPECT(dn_agent_env_id(NULL) == NULL);
  EXPECT(dn_agent_feature_group_count(NULL) == 0 && dn_agent_feature_group_name(agent, 99) == NULL);
  EXPECT(dn_agent_feature_group_name(agent, -1) == NULL && dn_agent_feature_group_name(NULL, 0) == NULL);
  EXPECT(dn_agent_decode_view_count(NULL) == 0 && dn_agent_decode_view_name(agent, 99) == NULL);
  EXPECT(dn_agent_decode_view_label(agent, -5) == NULL && dn_agent_decode_view_name(NULL, 0) == NULL);
  EXPECT(dn_trainer_env_steps(NULL) == 0 && dn_trainer_resumed(NULL) == 0 && dn_trainer_last_metrics(NULL) == NULL);
  EXPECT(dn_metrics_count(NULL) == 0 && dn_metrics_name(NULL, 0) == NULL && isnan(dn_metrics_value(NULL, 0)));
  EXPECT(dn_metrics_find(NULL, "x", 4.5) == 4.5 && dn_metrics_find(dn_trainer_last_metrics(trainer), NULL, 2.0) == 2.0);
  EXPECT(dn_metrics_name(dn_trainer_last_metrics(trainer), SIZE_MAX) == NULL);
  EXPECT(contains(dn_status_string(-12345), "unknown") && dn_last_error() != NULL);
  tried += 22;
  /* destroy(NULL) is a no-op everywhere. */
  dn_env_destroy(NULL), dn_agent_destroy(NULL), dn_agent_state_destroy(NULL), dn_trainer_destroy(NULL);
  tried += 4;
  /* The objects still work after all of it. */
  {
    dn_step_result r = DN_STEP_RESULT_INIT;
    EXPECT(dn_env_step(env, action, 2, obs, OBS, &r) == DN_OK);
    EXPECT(dn_agent_act(agent, state, obs, OBS, DN_ACT_MEAN, features, 2) == DN_OK);
  }
  dn_trainer_destroy(trainer), dn_agent_state_destroy(state), dn_agent_destroy(agent), dn_env_destroy(env);
  printf("c_bad_input_test: %zu bad calls tried; %d checks passed, %d failed\n", tried, passed, failed);
  return failed ? 1 : 0;
}
