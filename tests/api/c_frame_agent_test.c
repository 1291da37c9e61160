/* An agent that acts on stacked frames (model.kind = curl) through the C API: trained by dn_trainer_*, it
 * keeps the episode's last 3 frames in its dn_agent_state; the first frame after a reset fills the stack. */
#define _XOPEN_SOURCE 700 /* mkdtemp */
#include <denoise/denoise.h>

#include <stdlib.h>
#include <string.h>

#include "expect.h"

static int same(const float* a, const float* b, int n) { return memcmp(a, b, sizeof(float) * (size_t)n) == 0; }

int main(void) {
  char run_dir[] = "/tmp/denoise_c_frame_agent_XXXXXX";
  dn_trainer_params params;
  dn_trainer* trainer = NULL;
  dn_agent* agent = NULL;
  dn_agent_state *s1 = NULL, *s2 = NULL;
  dn_agent_info info = DN_AGENT_INFO_INIT;
  uint8_t *f1, *f2;
  float a1[8], b1[8], a2[8], b2[8], c1[8];
  double state[6] = {0};
  size_t i, frame;
  if (!mkdtemp(run_dir)) return 1;
  dn_trainer_params_init(&params);
  params.preset = "debug";
  params.model = "curl";
  params.run_dir = run_dir;
  EXPECT(dn_trainer_create(&trainer, &params) == DN_OK);
  if (!trainer) return 1;
  EXPECT(dn_trainer_run(trainer, 1200, NULL, NULL) == DN_OK); /* updates from 1000 env steps on */
  dn_trainer_destroy(trainer);

  EXPECT(dn_agent_load(&agent, run_dir) == DN_OK);
  if (!agent) return 1;
  EXPECT(dn_agent_get_info(agent, &info) == DN_OK);
  EXPECT(info.obs_height == 24 && info.obs_width == 24 && info.obs_channels == 3 && info.action_repeat == 4);
  EXPECT(info.state_dim == 0 && info.action_dim == 2);
  frame = (size_t)info.obs_height * (size_t)info.obs_width * 3;
  f1 = malloc(frame);
  f2 = malloc(frame);
  for (i = 0; i < frame; ++i) {
    f1[i] = (uint8_t)(i * 7);
    f2[i] = (uint8_t)(255 - i * 3);
  }
  EXPECT(dn_agent_state_create(agent, 1, &s1) == DN_OK);
  EXPECT(dn_agent_state_create(agent, 1, &s2) == DN_OK);
  /* The first frame of an episode fills the stack: two fresh states agree. */
  EXPECT(dn_agent_act(agent, s1, f1, frame, DN_ACT_MEAN, a1, 2) == DN_OK);
  EXPECT(dn_agent_act(agent, s2, f1, frame, DN_ACT_MEAN, b1, 2) == DN_OK);
  EXPECT(same(a1, b1, 2));
  /* The stack remembers: f2 after f1 is not f2 after a reset (f2 three times). */
  EXPECT(dn_agent_act(agent, s1, f2, frame, DN_ACT_MEAN, a2, 2) == DN_OK);
  EXPECT(dn_agent_state_reset(s2) == DN_OK);
  EXPECT(dn_agent_act(agent, s2, f2, frame, DN_ACT_MEAN, b2, 2) == DN_OK);
  EXPECT(!same(a2, b2, 2));
  /* A reset starts over: f1 again gives the first action again. */
  EXPECT(dn_agent_state_reset(s1) == DN_OK);
  EXPECT(dn_agent_act(agent, s1, f1, frame, DN_ACT_MEAN, c1, 2) == DN_OK);
  EXPECT(same(a1, c1, 2));
  for (i = 0; i < 2; ++i) EXPECT(a1[i] >= -1.0f && a1[i] <= 1.0f);
  /* It takes frames, not states; and whole frames. */
  EXPECT(dn_agent_act_state(agent, s1, state, 6, DN_ACT_MEAN, a1, 2) == DN_EINVAL);
  EXPECT(dn_agent_act(agent, s1, f1, frame - 1, DN_ACT_MEAN, a1, 2) == DN_EBUFSIZE);

  dn_agent_state_destroy(s1);
  dn_agent_state_destroy(s2);
  dn_agent_destroy(agent);
  free(f1);
  free(f2);
  fprintf(stderr, "c_frame_agent_test: %d passed, %d failed\n", passed, failed);
  return failed == 0 ? 0 : 1;
}
