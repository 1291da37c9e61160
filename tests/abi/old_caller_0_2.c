/* A caller built against the 0.2.0 headers (tests/abi/include-0.2.0, as released), run against this
 * library: its structs are 0.2's sizes and its _init calls are the pre-0.7 symbols. Every struct it
 * hands over is followed by a canary that no call may touch, and every value it reads is checked.
 * Usage: c_old_caller_test RUN_DIR (an empty or new directory). */
#include <denoise/denoise.h>

#include <stdio.h>
#include <string.h>

#include "../api/expect.h" /* its <denoise/denoise.h> is the 0.2.0 one too: the include path puts it first */

#if DN_VERSION_MINOR != 2
#error "this test must be compiled against the 0.2.0 headers"
#endif

enum { FILL = 0xAB, CANARY = 32 };
static int intact(const unsigned char* canary) {
  int i;
  for (i = 0; i < CANARY; ++i)
    if (canary[i] != FILL) return 0;
  return 1;
}

int main(int argc, char** argv) {
  struct { dn_env_params p; unsigned char canary[CANARY]; } env_params;
  struct { dn_env_info i; unsigned char canary[CANARY]; } env_info;
  struct { dn_step_result r; unsigned char canary[CANARY]; } step;
  struct { dn_trainer_params p; unsigned char canary[CANARY]; } trainer_params;
  struct { dn_agent_info i; unsigned char canary[CANARY]; } agent_info;
  struct { dn_bench_train_params p; unsigned char canary[CANARY]; } bench_params;
  dn_env* env = NULL;
  dn_trainer* trainer = NULL;
  dn_agent* agent = NULL;
  unsigned char obs[64 * 64 * 3];
  float action[2] = {0.5f, -0.5f};
  double returns[1];
  if (argc != 2) {
    fprintf(stderr, "usage: %s RUN_DIR\n", argv[0]);
    return 2;
  }
  EXPECT(strcmp(DN_VERSION_STRING, "0.2.0") == 0 && dn_version_string()[0] == '0');
  EXPECT(sizeof(dn_env_params) == 32 && sizeof(dn_agent_info) == 48 && sizeof(dn_bench_train_params) == 80);

  /* An env with 0.2's action_repeat field. */
  memset(&env_params, FILL, sizeof env_params);
  dn_env_params_init(&env_params.p);
  EXPECT(env_params.p.struct_size == sizeof(dn_env_params) && env_params.p.video_frames == 1000);
  EXPECT(env_params.p.action_repeat == 0 && intact(env_params.canary));
  env_params.p.action_repeat = 4;
  EXPECT(dn_env_create_with_params(&env, "reacher_easy", 3, &env_params.p) == DN_OK);
  memset(&env_info, FILL, sizeof env_info);
  env_info.i.struct_size = sizeof(dn_env_info);
  EXPECT(env && dn_env_get_info(env, &env_info.i) == DN_OK);
  EXPECT(env_info.i.action_repeat == 4 && env_info.i.max_episode_steps == 250 && env_info.i.action_dim == 2);
  EXPECT(intact(env_info.canary));
  EXPECT(dn_env_reset(env, obs, sizeof obs) == DN_OK);
  memset(&step, FILL, sizeof step);
  step.r.struct_size = sizeof(dn_step_result);
  EXPECT(dn_env_step(env, action, 2, obs, sizeof obs, &step.r) == DN_OK);
  EXPECT(step.r.episode_step == 1 && step.r.terminated == 0 && intact(step.canary));
  dn_env_destroy(env);

  /* A short debug-preset run, saved, loaded as an agent. */
  memset(&trainer_params, FILL, sizeof trainer_params);
  dn_trainer_params_init(&trainer_params.p);
  EXPECT(trainer_params.p.struct_size == sizeof(dn_trainer_params) && trainer_params.p.threads == 1);
  EXPECT(intact(trainer_params.canary));
  trainer_params.p.preset = "debug";
  trainer_params.p.env_id = "reacher_easy";
  trainer_params.p.seed = 5;
  trainer_params.p.run_dir = argv[1];
  EXPECT(dn_trainer_create(&trainer, &trainer_params.p) == DN_OK);
  EXPECT(trainer && dn_trainer_run(trainer, 1000, NULL, NULL) == DN_OK);
  EXPECT(dn_trainer_env_steps(trainer) >= 1000);
  EXPECT(dn_trainer_evaluate(trainer, 1, 7, returns, 1) == DN_OK && returns[0] >= 0.0);
  EXPECT(dn_trainer_save(trainer) == DN_OK);
  dn_trainer_destroy(trainer);
  EXPECT(dn_agent_load(&agent, argv[1]) == DN_OK);
  memset(&agent_info, FILL, sizeof agent_info);
  agent_info.i.struct_size = sizeof(dn_agent_info);
  EXPECT(agent && dn_agent_get_info(agent, &agent_info.i) == DN_OK);
  EXPECT(agent_info.i.struct_size == 48 && agent_info.i.action_dim == 2 && agent_info.i.obs_height == 64);
  EXPECT(agent_info.i.x_feature_dim > 0 && agent_info.i.env_steps >= 1000 && agent_info.i.action_repeat == 2);
  EXPECT(intact(agent_info.canary));
  dn_agent_destroy(agent);

  /* 0.2's bench params (before 0.4 appended state_dim): the init writes no more than it has. */
  memset(&bench_params, FILL, sizeof bench_params);
  dn_bench_train_params_init(&bench_params.p);
  EXPECT(bench_params.p.struct_size == 80 && bench_params.p.threads == 2 && intact(bench_params.canary));

  printf("c_old_caller_test: %d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}
