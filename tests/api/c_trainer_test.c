/* The trainer and agent C API from C99: configuration errors, a short debug run with a progress
 * callback that aborts, resume, evaluate, and an agent embedded in an env loop from two threads. */
#define _XOPEN_SOURCE 700 /* mkdtemp */
#include <denoise/denoise.h>

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "expect.h"

/* Counts calls; asks to stop once the run has passed 1500 env steps. */
typedef struct {
  int calls;
  double last_env_steps, first_stop;
} progress_log;

static int32_t stop_after_1500(const dn_metrics* m, void* user) {
  progress_log* log = (progress_log*)user;
  ++log->calls;
  log->last_env_steps = dn_metrics_find(m, "env_steps", -1);
  if (log->last_env_steps >= 1500 && log->first_stop < 0) log->first_stop = log->last_env_steps;
  return log->last_env_steps >= 1500 ? 1 : 0;
}

/* One episode of the agent acting on an env; writes the first 50 actions and returns the return. */
typedef struct {
  const dn_agent* agent;
  uint64_t seed;
  float actions[100];
  double total;
  dn_status status;
} episode_job;

static void* play_episode(void* arg) {
  episode_job* job = (episode_job*)arg;
  dn_env* env = NULL;
  dn_env_info info = DN_ENV_INFO_INIT;
  dn_agent_state* state = NULL;
  dn_step_result r = DN_STEP_RESULT_INIT;
  uint8_t* obs;
  size_t obs_size;
  float action[2];
  int t = 0;
  job->total = 0;
  job->status = dn_env_create(&env, dn_agent_env_id(job->agent), job->seed);
  if (job->status != DN_OK) return NULL;
  dn_env_get_info(env, &info);
  obs_size = (size_t)info.obs_height * (size_t)info.obs_width * (size_t)info.obs_channels;
  obs = (uint8_t*)malloc(obs_size);
  job->status = dn_agent_state_create(job->agent, job->seed, &state);
  if (job->status == DN_OK) job->status = dn_env_reset(env, obs, obs_size);
  while (job->status == DN_OK && !r.truncated && !r.terminated) {
    job->status = dn_agent_act(job->agent, state, obs, obs_size, DN_ACT_MODE, action, 2);
    if (job->status != DN_OK) break;
    if (t < 50) {
      job->actions[2 * t] = action[0];
      job->actions[2 * t + 1] = action[1];
    }
    ++t;
    job->status = dn_env_step(env, action, 2, obs, obs_size, &r);
    job->total += r.reward;
  }
  dn_agent_state_destroy(state);
  free(obs);
  dn_env_destroy(env);
  return NULL;
}

/* The SAC rows' names and shapes, in order. */
struct sac_rows {
  int count;
  char names[2][32];
  int32_t batch[2], chunk[2];
};

static int32_t record_sac_row(const dn_bench_row* row, void* user) {
  struct sac_rows* seen = (struct sac_rows*)user;
  EXPECT(row->flops > 0 && row->ms > 0 && row->frames == (int64_t)row->batch * row->chunk);
  if (seen->count < 2) {
    snprintf(seen->names[seen->count], sizeof seen->names[0], "%s", row->name);
    seen->batch[seen->count] = row->batch;
    seen->chunk[seen->count] = row->chunk;
  }
  ++seen->count;
  return 0;
}

static int32_t count_row(const dn_bench_row* row, void* user) {
  /* 0.3.0 rows carry the roofline: the counted FLOPs, the peak measured in the same call, their ratio. */
  if (row->struct_size >= sizeof(dn_bench_row)) {
    EXPECT(row->flops > 0 && row->peak_gflops > 0 && row->cpu_model != NULL);
    EXPECT(fabs(row->gflops - row->flops / row->ms * 1e-6) <= 1e-6 * row->gflops);
    EXPECT(fabs(row->peak_fraction - row->gflops / row->peak_gflops) <= 1e-9);
  }
  ++*(int*)user;
  return 0;
}

int main(void) {
  char run_dir[] = "/tmp/denoise_c_trainer_XXXXXX";
  dn_trainer_params params;
  dn_trainer* trainer = (dn_trainer*)&passed;
  const char* bad_key[] = {"train.batch_sise=3"};
  const char* bad_value[] = {"train.batch_size=-3"};
  const char* settings[] = {"test.episodes=1"};
  progress_log log = {0, 0, -1};
  double returns[3], trainer_returns[3];
  char small[4];
  size_t needed = 0;
  char* toml;
  dn_agent* agent = NULL;
  dn_agent_info ainfo = DN_AGENT_INFO_INIT;
  float features[64];
  episode_job jobs[2];
  episode_job solo;
  pthread_t threads[2];
  int i;

  if (!mkdtemp(run_dir)) {
    perror("mkdtemp");
    return 1;
  }
  dn_trainer_params_init(&params);
  EXPECT(params.struct_size == sizeof(params) && params.seed == -1 && params.threads == 1);
  EXPECT(strcmp(params.preset, "quick") == 0); /* the CLI's default too */
  EXPECT(params.distributed == NULL);          /* one process */

  /* Configuration errors name the problem and create nothing. */
  params.preset = "fast";
  EXPECT(dn_trainer_create(&trainer, &params) == DN_EINVAL);
  EXPECT(trainer == NULL);
  EXPECT(contains(dn_last_error(), "fast") && contains(dn_last_error(), "debug"));
  params.preset = "debug";
  params.settings = bad_key;
  params.settings_count = 1;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "train.batch_sise"));
  params.settings = bad_value;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "train.batch_size"));
  params.settings = settings;
  params.env_id = "no_such_env";
  EXPECT(dn_trainer_create(&trainer, &params) == DN_ENOTFOUND);
  params.env_id = "reacher_easy";
  params.struct_size = 8;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_EVERSION);
  params.struct_size = sizeof(params);
  EXPECT(dn_trainer_create(NULL, &params) == DN_EINVAL);
  dn_trainer_destroy(NULL); /* a no-op */
  params.distributed = "torus";
  EXPECT(dn_trainer_create(&trainer, &params) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "torus") && contains(dn_last_error(), "auto"));
  EXPECT(dn_trainer_rank(NULL) == 0 && dn_trainer_processes(NULL) == 0);
  params.distributed = "auto"; /* no MPI launcher started this test: one process */

  /* The training benchmark takes the same settings: applied (a bad value is refused naming the key). */
  {
    dn_bench_train_params bp;
    const char* depth_zero[] = {"model.cnn_depth=0"};
    const char* small_policy[] = {"policy.hidden=8", "policy.horizon=3"};
    dn_bench_train_params_init(&bp);
    EXPECT(bp.settings == NULL && bp.settings_count == 0);
    bp.preset = "debug";
    bp.threads = 1;
    bp.repeats = 1;
    bp.rows = DN_BENCH_TRAIN_POLICY;
    bp.settings_count = 1;
    EXPECT(dn_bench_train_run(&bp, count_row, &i) == DN_EINVAL); /* settings NULL with a count */
    bp.settings = depth_zero;
    EXPECT(dn_bench_train_run(&bp, count_row, &i) == DN_EINVAL);
    EXPECT(contains(dn_last_error(), "model.cnn_depth"));
    bp.settings = small_policy;
    bp.settings_count = 2;
    i = 0;
    EXPECT(dn_bench_train_run(&bp, count_row, &i) == DN_OK && i == 1);

    /* The PyTorch reference's input: written where asked, errors named. */
    {
      char case_path[sizeof run_dir + 32];
      FILE* f;
      snprintf(case_path, sizeof case_path, "%s/case.safetensors", run_dir);
      EXPECT(dn_bench_train_write_case(&bp, NULL) == DN_EINVAL);
      EXPECT(contains(dn_last_error(), "path"));
      EXPECT(dn_bench_train_write_case(&bp, "/nonexistent-dir/case.safetensors") == DN_EIO);
      EXPECT(dn_bench_train_write_case(&bp, case_path) == DN_OK);
      f = fopen(case_path, "rb");
      EXPECT(f != NULL);
      if (f) {
        char magic[16] = {0};
        EXPECT(fread(magic, 1, 9, f) == 9 && magic[8] == '{'); /* 8-byte header length, then the JSON header */
        fclose(f);
      }
      remove(case_path);
    }

    /* The SAC rows (0.4.0): selected by their bits, in bit order, each with its own batch shape (the state
     * row's from the debug preset's --model state: 32 x 2); a 0.3-sized struct, without state_dim, still
     * runs them; a case of a SAC row and another row is refused. */
    {
      struct sac_rows seen;
      memset(&seen, 0, sizeof seen);
      bp.settings = NULL;
      bp.settings_count = 0;
      bp.rows = DN_BENCH_TRAIN_LATENT_SAC | DN_BENCH_TRAIN_STATE_SAC;
      EXPECT(bp.state_dim == 17);
      bp.state_dim = 0;
      EXPECT(dn_bench_train_run(&bp, record_sac_row, &seen) == DN_EINVAL);
      EXPECT(contains(dn_last_error(), "state_dim"));
      bp.state_dim = 17;
      EXPECT(dn_bench_train_run(&bp, record_sac_row, &seen) == DN_OK && seen.count == 2);
      EXPECT(strcmp(seen.names[0], "latent_sac_update") == 0 && seen.batch[0] == 4 && seen.chunk[0] == 8);
      EXPECT(strcmp(seen.names[1], "state_sac_update") == 0 && seen.batch[1] == 32 && seen.chunk[1] == 2);
      bp.struct_size = (uint32_t)offsetof(dn_bench_train_params, state_dim);
      bp.rows = DN_BENCH_TRAIN_STATE_SAC;
      bp.state_dim = 0; /* beyond a 0.3 struct: not read */
      seen.count = 0;
      EXPECT(dn_bench_train_run(&bp, record_sac_row, &seen) == DN_OK && seen.count == 1);
      bp.struct_size = (uint32_t)offsetof(dn_bench_train_params, state_dim) - 8;
      EXPECT(dn_bench_train_run(&bp, record_sac_row, &seen) == DN_EVERSION);
      bp.struct_size = sizeof bp;
      bp.state_dim = 17;
      bp.rows = DN_BENCH_TRAIN_STATE_SAC | DN_BENCH_TRAIN_POLICY;
      EXPECT(dn_bench_train_write_case(&bp, "/nonexistent-dir/case.safetensors") == DN_EINVAL);
      EXPECT(contains(dn_last_error(), "SAC"));
    }
  }

  /* Train with a callback that stops: the run ends at its episode's end (2000) with a checkpoint. */
  params.run_dir = run_dir;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_OK);
  if (!trainer) return 1;
  EXPECT(dn_trainer_resumed(trainer) == 0);
  EXPECT(dn_trainer_rank(trainer) == 0 && dn_trainer_processes(trainer) == 1);
  EXPECT(dn_trainer_run(trainer, 4000, stop_after_1500, &log) == DN_EABORTED);
  EXPECT(log.calls >= 2 && log.first_stop == 1500 && log.last_env_steps == 2000);
  EXPECT(dn_trainer_env_steps(trainer) == 2000);
  EXPECT(dn_metrics_count(dn_trainer_last_metrics(trainer)) > 0);
  EXPECT(dn_metrics_name(dn_trainer_last_metrics(trainer), 100000) == NULL);
  EXPECT(isnan(dn_metrics_value(dn_trainer_last_metrics(trainer), 100000)));
  EXPECT(dn_trainer_config_toml(trainer, small, sizeof(small), &needed) == DN_EBUFSIZE && needed > 100);
  toml = (char*)malloc(needed);
  EXPECT(dn_trainer_config_toml(trainer, toml, needed, NULL) == DN_OK);
  EXPECT(contains(toml, "batch_size = 4") && contains(toml, "episodes = 1"));
  free(toml);
  EXPECT(dn_trainer_evaluate(trainer, 3, 9, returns, 2) == DN_EBUFSIZE);
  EXPECT(dn_trainer_evaluate(trainer, 0, 9, returns, 3) == DN_EINVAL);
  EXPECT(dn_trainer_evaluate(trainer, 3, 9, returns, 3) == DN_OK);
  for (i = 0; i < 3; ++i) EXPECT(returns[i] >= 0 && returns[i] <= 500);
  dn_trainer_destroy(trainer);

  /* Re-creating on the run directory resumes; the rest of the run needs no callback. */
  EXPECT(dn_trainer_create(&trainer, &params) == DN_OK);
  if (!trainer) return 1;
  EXPECT(dn_trainer_resumed(trainer) == 1);
  EXPECT(dn_trainer_env_steps(trainer) == 2000);
  EXPECT(dn_trainer_run(trainer, 3000, NULL, NULL) == DN_OK);
  EXPECT(dn_trainer_env_steps(trainer) == 3000);
  EXPECT(dn_trainer_save(trainer) == DN_OK);
  EXPECT(dn_trainer_evaluate(trainer, 3, 9, trainer_returns, 3) == DN_OK);
  dn_trainer_destroy(trainer);

  /* The agent: errors, info, features, and two threads acting at once give the same actions as one. */
  EXPECT(dn_agent_load(&agent, "/nonexistent/run") == DN_ENOTFOUND);
  EXPECT(agent == NULL);
  EXPECT(dn_agent_load(&agent, run_dir) == DN_OK);
  if (!agent) return 1;
  EXPECT(strcmp(dn_agent_env_id(agent), "reacher_easy") == 0);
  EXPECT(dn_agent_get_info(agent, &ainfo) == DN_OK);
  EXPECT(ainfo.action_dim == 2 && ainfo.obs_height == 64 && ainfo.obs_channels == 3 && ainfo.env_steps == 3000);
  EXPECT(ainfo.x_feature_dim == 20 && ainfo.y_feature_dim == 20 && ainfo.z_feature_dim == 0); /* debug: 16 + 4 */
  EXPECT(ainfo.action_repeat == 2);
  {
    /* One seed, one set of episodes: the loaded agent's evaluation equals the trainer's, at any thread
     * count; the random baseline plays the same envs. */
    dn_eval_params ep = DN_EVAL_PARAMS_INIT;
    double agent_returns[3], random_returns[3], again[3];
    ep.episodes = 3;
    ep.seed = 9;
    ep.threads = 2;
    ep.random_baseline = 1;
    EXPECT(dn_agent_evaluate(agent, &ep, agent_returns, 3, random_returns, 3) == DN_OK);
    for (i = 0; i < 3; ++i) EXPECT(agent_returns[i] == trainer_returns[i]);
    ep.threads = 1;
    ep.random_baseline = 0;
    EXPECT(dn_agent_evaluate(agent, &ep, again, 3, NULL, 0) == DN_OK);
    for (i = 0; i < 3; ++i) EXPECT(again[i] == agent_returns[i] && random_returns[i] >= 0 && random_returns[i] <= 500);
    ep.random_baseline = 1;
    EXPECT(dn_agent_evaluate(agent, &ep, again, 3, NULL, 0) == DN_EINVAL);
    EXPECT(dn_agent_evaluate(agent, &ep, again, 2, random_returns, 3) == DN_EBUFSIZE);
    ep.mode = 9;
    EXPECT(dn_agent_evaluate(agent, &ep, again, 3, random_returns, 3) == DN_EINVAL);
    ep.mode = -1;
    ep.env_id = "cheetah_run";
    EXPECT(dn_agent_evaluate(agent, &ep, again, 3, random_returns, 3) == DN_EINVAL); /* 6 actions, not 2 */
    EXPECT(dn_agent_evaluate(NULL, &ep, again, 3, random_returns, 3) == DN_EINVAL);
  }
  {
    dn_agent_state* st = NULL;
    uint8_t obs[64 * 64 * 3];
    float a[2];
    memset(obs, 128, sizeof(obs));
    EXPECT(dn_agent_state_create(agent, 1, &st) == DN_OK);
    EXPECT(dn_agent_act(agent, st, obs, sizeof(obs) - 1, DN_ACT_MODE, a, 2) == DN_EBUFSIZE);
    EXPECT(dn_agent_act(agent, st, obs, sizeof(obs), 7, a, 2) == DN_EINVAL);
    EXPECT(dn_agent_act(agent, st, obs, sizeof(obs), DN_ACT_MODE, a, 3) == DN_EINVAL);
    EXPECT(dn_agent_act(agent, st, obs, sizeof(obs), DN_ACT_SAMPLE, a, 2) == DN_OK);
    EXPECT(fabsf(a[0]) <= 1 && fabsf(a[1]) <= 1);
    {
      /* DN_ACT_MEAN: tanh of the policy mean, inside (-1, 1); two states with one seed act alike. */
      dn_agent_state* s2 = NULL;
      float b[2];
      EXPECT(ainfo.test_mode == DN_ACT_MODE); /* the debug preset keeps the reference test policy */
      dn_agent_state_destroy(st);
      EXPECT(dn_agent_state_create(agent, 1, &st) == DN_OK);
      EXPECT(dn_agent_state_create(agent, 1, &s2) == DN_OK);
      EXPECT(dn_agent_act(agent, st, obs, sizeof(obs), DN_ACT_MEAN, a, 2) == DN_OK);
      EXPECT(dn_agent_act(agent, s2, obs, sizeof(obs), DN_ACT_MEAN, b, 2) == DN_OK);
      EXPECT(a[0] == b[0] && a[1] == b[1] && fabsf(a[0]) < 1 && fabsf(a[1]) < 1);
      dn_agent_state_destroy(s2);
    }
    EXPECT(dn_agent_state_features(st, DN_LATENT_X, features, 19) == DN_EBUFSIZE);
    EXPECT(dn_agent_state_features(st, DN_LATENT_X, features, 64) == DN_OK);
    EXPECT(dn_agent_state_features(st, 5, features, 64) == DN_EINVAL);
    EXPECT(dn_agent_state_reset(st) == DN_OK);
    dn_agent_state_destroy(st);
    dn_agent_state_destroy(NULL);
  }
  solo.agent = agent;
  solo.seed = 11;
  play_episode(&solo);
  EXPECT(solo.status == DN_OK);
  for (i = 0; i < 2; ++i) {
    jobs[i].agent = agent;
    jobs[i].seed = 11 + (uint64_t)i;
    pthread_create(&threads[i], NULL, play_episode, &jobs[i]);
  }
  for (i = 0; i < 2; ++i) pthread_join(threads[i], NULL);
  EXPECT(jobs[0].status == DN_OK && jobs[1].status == DN_OK);
  EXPECT(memcmp(jobs[0].actions, solo.actions, sizeof(solo.actions)) == 0);
  EXPECT(jobs[0].total == solo.total);
  EXPECT(memcmp(jobs[0].actions, jobs[1].actions, sizeof(solo.actions)) != 0);
  dn_agent_destroy(agent);
  dn_agent_destroy(NULL);

  {
    char cmd[128];
    snprintf(cmd, sizeof(cmd), "rm -rf %s", run_dir);
    if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", run_dir);
  }
  printf("%d passed, %d failed\n", passed, failed);
  return failed == 0 ? 0 : 1;
}
