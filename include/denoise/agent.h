/* denoise/agent.h: a trained agent for embedding: load it, then act on observations.
 *
 * The agent (weights) is read-only after loading and may be shared by several threads; per-episode
 * state (the filtered latent and the last action) lives in a dn_agent_state, one per thread or env.
 *
 *   dn_agent* agent; dn_agent_state* state;
 *   dn_agent_load(&agent, "runs/reacher");
 *   dn_agent_state_create(agent, 7, &state);
 *   dn_env_reset(env, obs, obs_size);                   (then, each step:)
 *   dn_agent_act(agent, state, obs, obs_size, DN_ACT_MODE, action, action_dim);
 */
#ifndef DENOISE_AGENT_H
#define DENOISE_AGENT_H

#include <stddef.h>
#include <stdint.h>

#include "export.h"
#include "status.h"

DN_BEGIN_DECL

typedef struct dn_agent dn_agent;
typedef struct dn_agent_state dn_agent_state;

/* How dn_agent_act chooses an action. */
#define DN_ACT_MODE 0     /* best of 100 policy samples by log-prob (the reference test policy) */
#define DN_ACT_SAMPLE 1   /* one policy sample */
#define DN_ACT_EXPLORE 2  /* one sample plus the training exploration noise, clipped to [-1, 1] */
#define DN_ACT_MEAN 3     /* tanh of the policy's mean: deterministic */

/* Which latent part dn_agent_state_features returns. */
#define DN_LATENT_X 0  /* signal: [h^x, s^x] */
#define DN_LATENT_Y 1  /* noise: [h^y, s^y] (empty for Dreamer) */
#define DN_LATENT_Z 2  /* [h^z, s^z] (empty unless the z variant was trained) */

typedef struct dn_agent_info {
  uint32_t struct_size;
  int32_t action_dim;
  int32_t obs_height, obs_width, obs_channels;
  int32_t x_feature_dim, y_feature_dim, z_feature_dim;
  int64_t env_steps;  /* env steps the checkpoint was trained for */
  int32_t test_mode;  /* the DN_ACT_* mode of the run's test episodes (config test.policy) */
  /* Control steps per agent step the agent was trained with (config env.action_repeat): create the envs
   * it acts in with dn_env_params.action_repeat set to it. Added in 0.2.0, in what was tail padding. */
  int32_t action_repeat;
  /* Added in 0.4.0 (a struct of 0.2's size, without it, is still accepted): the length of the env state
   * the agent acts on, nonzero only for agents trained with model.kind = state (`denoise train --model
   * state`), which take states through dn_agent_act_state and no images; their feature dims are 0. */
  int32_t state_dim;
} dn_agent_info;

#define DN_AGENT_INFO_INIT {sizeof(dn_agent_info), 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}

/* Load from a run directory (its latest checkpoint) or a checkpoint directory. Errors: DN_ENOTFOUND,
 * DN_EFORMAT (corrupt or mismatched files), DN_EVERSION, DN_EINVAL. */
DN_API dn_status dn_agent_load(dn_agent** out, const char* run_or_checkpoint);
DN_API void dn_agent_destroy(dn_agent* agent);
DN_API dn_status dn_agent_get_info(const dn_agent* agent, dn_agent_info* out);
/* The env id the agent was trained on (static for the agent's lifetime). */
DN_API const char* dn_agent_env_id(const dn_agent* agent);

/* Per-episode acting state with its own random stream. The agent must outlive it. */
DN_API dn_status dn_agent_state_create(const dn_agent* agent, uint64_t seed, dn_agent_state** out);
DN_API void dn_agent_state_destroy(dn_agent_state* state);
/* Forget the episode (zero latent and action): call at every env reset. */
DN_API dn_status dn_agent_state_reset(dn_agent_state* state);

/* Filter observation o_t (uint8 HWC, obs_size bytes) into the state and write a_t (action_dim floats
 * in [-1, 1]). Errors: DN_EINVAL (NULL, unknown mode, action_dim mismatch), DN_EBUFSIZE (obs too
 * small, or an agent that acts on the env's state: dn_agent_act_state). Thread-safe for different states
 * of the same agent. An agent without a world model that acts on stacked frames (model.kind = curl,
 * since 0.8) keeps the episode's last frames in the state: pass every frame once, in order; the first
 * after dn_agent_state_create or _reset fills the stack (as the env's reset frame does in training). */
DN_API dn_status dn_agent_act(const dn_agent* agent, dn_agent_state* state, const uint8_t* obs, size_t obs_size,
                              int32_t mode, float* action, size_t action_dim);

/* For an agent that acts on the env's true state (dn_agent_info.state_dim > 0): write a_t for state s_t,
 * as dn_env_get_state gives it (state_dim doubles). Added in 0.4.0. Errors: DN_EINVAL (NULL, unknown
 * mode, action_dim mismatch, an agent that acts on images), DN_EBUFSIZE (n < state_dim). Thread-safe
 * for different states of the same agent. */
DN_API dn_status dn_agent_act_state(const dn_agent* agent, dn_agent_state* state, const double* env_state, size_t n,
                                    int32_t mode, float* action, size_t action_dim);

/* The posterior features of the last filtered observation for part DN_LATENT_X/Y/Z: the denoised
 * representation, for probes and downstream tasks. Errors: DN_EINVAL, DN_EBUFSIZE (n too small). */
DN_API dn_status dn_agent_state_features(const dn_agent_state* state, int32_t part, float* out, size_t n);

/* Every frame of an evaluation episode (uint8 HWC, frame_size bytes, the reset frame first), from the
 * worker thread playing it: calls for different episodes may run concurrently, those of one episode
 * come in order. The frame is borrowed for the call. */
typedef void (*dn_frame_callback)(void* user, int32_t episode, const uint8_t* frame, size_t frame_size);

typedef struct dn_eval_params {
  uint32_t struct_size;
  int32_t episodes;         /* test episodes (default 10) */
  uint64_t seed;            /* the set of episodes (default 1841) */
  int32_t mode;             /* DN_ACT_* without exploration noise, or -1 (default): the run's test mode */
  int32_t threads;          /* worker threads, one episode each at a time (default 1); returns do not depend on it */
  int32_t random_baseline;  /* nonzero: also play uniform random actions on the same env seeds */
  const char* env_id;       /* Nullable: the env to play (default: the agent's own); same action and image size */
  dn_frame_callback on_frame; /* Nullable */
  void* user;               /* handed to on_frame */
} dn_eval_params;

#define DN_EVAL_PARAMS_INIT {sizeof(dn_eval_params), 10, 1841, -1, 1, 0, NULL, NULL, NULL}
/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_eval_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_eval_params_init_size(dn_eval_params* params, uint32_t struct_size);
#define dn_eval_params_init(params) ((void)dn_eval_params_init_size((params), (uint32_t)sizeof(dn_eval_params)))

/* Added in 0.4.0. Play test episodes with the agent, the protocol every evaluation of denoise uses (dn_trainer_evaluate,
 * the trainer's test rounds, `denoise eval`): episode e runs in a fresh env seeded from (seed, e) for the
 * env's whole time limit, with a fresh acting state seeded from (seed, e); one seed means one set of
 * episodes everywhere. Writes returns[0..episodes) and, with random_baseline, random_returns[0..episodes)
 * (otherwise random_returns may be NULL). params may be NULL (the defaults). Errors: DN_EINVAL (NULL,
 * episodes or threads < 1, unknown mode, an env that does not fit the agent), DN_EBUFSIZE, DN_ENOTFOUND
 * (unknown env id). Thread-safe: the agent is only read. */
DN_API dn_status dn_agent_evaluate(const dn_agent* agent, const dn_eval_params* params, double* returns, size_t n,
                                   double* random_returns, size_t random_n);

DN_END_DECL

#endif /* DENOISE_AGENT_H */
