/* denoise/env.h: environments (physics, rendering, distractors) behind one handle.
 *
 * An environment is a seeded simulator with image observations. Observations are uint8 RGB images in
 * HWC order (row-major, height x width x channels), written into buffers the caller owns. Actions are
 * float32 in [-1, 1]; values outside are clipped. Episodes follow Gymnasium: reset() starts one, step()
 * advances by one agent step (action_repeat control steps, rewards summed), and the time limit sets
 * `truncated` (the tasks here never terminate on their own).
 *
 * Thread-safety: a dn_env may be used by one thread at a time. Different envs are independent and may be
 * used from different threads concurrently; one env never changes another's results.
 *
 * Basic use:
 *   dn_env* env = NULL;
 *   if (dn_env_create(&env, "reacher_easy", 42) != DN_OK) { puts(dn_last_error()); return 1; }
 *   dn_env_info info = DN_ENV_INFO_INIT;
 *   dn_env_get_info(env, &info);
 *   size_t obs_size = (size_t)info.obs_height * info.obs_width * info.obs_channels;
 *   uint8_t* obs = malloc(obs_size);
 *   float action[2] = {0.5f, -0.5f};
 *   dn_step_result r = DN_STEP_RESULT_INIT;
 *   dn_env_reset(env, obs, obs_size);
 *   do { dn_env_step(env, action, 2, obs, obs_size, &r); } while (!r.terminated && !r.truncated);
 *   dn_env_destroy(env);
 */
#ifndef DENOISE_ENV_H
#define DENOISE_ENV_H

#include <stddef.h>
#include <stdint.h>

#include "export.h"
#include "status.h"

DN_BEGIN_DECL

/* Opaque environment handle. */
typedef struct dn_env dn_env;

/* Static facts about an environment. The caller sets struct_size = sizeof(dn_env_info) before the call
 * (`dn_env_info info = DN_ENV_INFO_INIT;`); fields are only ever appended. */
typedef struct dn_env_info {
  uint32_t struct_size;
  int32_t action_dim;         /* length of the action vector */
  int32_t obs_height;         /* observation image height in pixels */
  int32_t obs_width;          /* observation image width in pixels */
  int32_t obs_channels;       /* 3 (RGB) */
  int32_t state_dim;          /* length of dn_env_get_state's vector */
  int32_t noise_state_dim;    /* length of dn_env_get_noise_state's vector (0 without distractors) */
  int32_t max_episode_steps;  /* agent steps per episode (control steps / action_repeat) */
  int32_t action_repeat;      /* control steps per agent step */
  double control_timestep;    /* simulated seconds per control step */
  double physics_timestep;    /* simulated seconds per physics step */
} dn_env_info;

/* A dn_env_info with struct_size set and every other field zero (complete, so -Wextra stays quiet). */
#define DN_ENV_INFO_INIT {sizeof(dn_env_info), 0, 0, 0, 0, 0, 0, 0, 0, 0.0, 0.0}

/* Result of one agent step. The caller sets struct_size = sizeof(dn_step_result). */
typedef struct dn_step_result {
  uint32_t struct_size;
  float reward;             /* sum of the control-step rewards over the action repeat */
  int32_t terminated;       /* 1 if the task ended the episode (never, for the DMC tasks) */
  int32_t truncated;        /* 1 if the time limit ended the episode */
  int32_t episode_step;     /* agent steps taken in this episode, including this one */
} dn_step_result;

/* A dn_step_result with struct_size set and every other field zero. */
#define DN_STEP_RESULT_INIT {sizeof(dn_step_result), 0.0f, 0, 0, 0}

/* Options for dn_env_create_with_params. Initialise with dn_env_params_init, then change fields. */
typedef struct dn_env_params {
  uint32_t struct_size;
  /* Nullable. Directory of natural videos (.avi, .mp4, .mkv, ...) for the video-background variants.
   * NULL or "": $DENOISE_VIDEO_DIR if set, else the AVI files of Debian's opencv-doc package
   * (/usr/share/doc/opencv-doc/examples/data). Borrowed: only read during the create call. */
  const char* video_dir;
  int32_t video_frames;               /* frames kept from the shuffled video list; default 1000 */
  int32_t video_restart_each_episode; /* 1: draw a new start frame at every reset; default 0, as Denoised MDP */
  /* Control steps per agent step (rewards summed); default 0: the env's own, 2 for every env here (the
   * paper's). A repeat that does not divide the time limit (1000 control steps) makes the last agent step
   * shorter. Appended in 0.2.0: the 0.1 struct_size (without it) is accepted and means 0. */
  int32_t action_repeat;
  int32_t padding_0_2; /* the 0.2 struct's tail padding: ignored (callers of that size may leave it unset) */
  /* Since 0.8. Square observations of this many pixels; default 0: the env's own (64 for the DMC ids, 96
   * for the desk). The DMC ids render any size from 16 to 512 with their distractors (the pixel SAC
   * baselines: 84 or 100, dn_agent_info.obs_height of their agents); the desk only 96. DN_EINVAL otherwise. */
  int32_t image_size;
  int32_t reserved_0_8; /* keep 0 (no tail padding: every byte of the struct is a field) */
} dn_env_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_env_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_env_params_init_size(dn_env_params* params, uint32_t struct_size);
#define dn_env_params_init(params) ((void)dn_env_params_init_size((params), (uint32_t)sizeof(dn_env_params)))

/* Number of registered environment ids (including aliases). Thread-safe. */
DN_API size_t dn_env_count(void);

/* The i-th registered id (static string), or NULL if i >= dn_env_count(). Thread-safe. */
DN_API const char* dn_env_id(size_t i);

/* Create an environment by id, seeded with `seed` (every random choice of the env, including each
 * episode's initial state, derives from it). On success *out owns a new env; free it with
 * dn_env_destroy. Errors: DN_EINVAL (out or env_id NULL), DN_ENOTFOUND (unknown id; the message lists
 * the valid ids), DN_EUNSUPPORTED (no offscreen OpenGL), DN_ENOMEM. On failure *out is set to NULL. */
DN_API dn_status dn_env_create(dn_env** out, const char* env_id, uint64_t seed);

/* dn_env_create with options. params may be NULL (defaults). The video-background variants decode their
 * videos here (once per process, shared between envs): an empty, missing or unreadable video source is
 * DN_ENOTFOUND or DN_EIO, never a black background. Also DN_EVERSION (unknown params->struct_size),
 * DN_EINVAL (video_frames < 1, action_repeat < 0 or above the time limit). */
DN_API dn_status dn_env_create_with_params(dn_env** out, const char* env_id, uint64_t seed,
                                           const dn_env_params* params);

/* Destroy an environment. NULL is a no-op. */
DN_API void dn_env_destroy(dn_env* env);

/* Fill *out (struct_size set by the caller). Errors: DN_EINVAL (NULL), DN_EVERSION (struct_size not
 * one this library knows). */
DN_API dn_status dn_env_get_info(const dn_env* env, dn_env_info* out);

/* Start a new episode from a random initial state drawn from the env's RNG, and render the first
 * observation into obs (obs_size bytes, at least height*width*channels). obs may be NULL with
 * obs_size 0 to skip rendering (physics-only use). Errors: DN_EINVAL, DN_EBUFSIZE (obs too small;
 * nothing changed). */
DN_API dn_status dn_env_reset(dn_env* env, uint8_t* obs, size_t obs_size);

/* Advance one agent step with `action` (action_dim floats, clipped to [-1, 1]), render the observation
 * after the last control step into obs (NULL with obs_size 0 skips rendering), and fill *out
 * (struct_size set by the caller). Errors: DN_EINVAL (NULL arguments, action_dim not the env's, a NaN or
 * infinite action: the env is unchanged), DN_EBUFSIZE (obs too small: unchanged), DN_EVERSION (unknown
 * struct_size), DN_ESTATE (no reset yet, or the episode has ended: call dn_env_reset). */
DN_API dn_status dn_env_step(dn_env* env, const float* action, size_t action_dim, uint8_t* obs,
                             size_t obs_size, dn_step_result* out);

/* Render the noiseless twin of the current observation into obs (obs_size bytes, as dn_env_reset):
 * the same physics state without the distractor layers (no video background, no camera jitter), i.e.
 * the frame the noiseless variant of the task shows in this state. It draws no randomness and changes
 * nothing. For the per-region reconstruction error: pixels where it equals the observation belong to
 * the agent and the scene, the others to the background. Errors: DN_EINVAL (NULL, or an env whose
 * distractors are part of its scene: the desk), DN_EBUFSIZE, DN_ESTATE (no reset yet). */
DN_API dn_status dn_env_render_noiseless(dn_env* env, uint8_t* obs, size_t obs_size);

/* Copy the true low-dimensional state (state_dim doubles) into out. For reacher: shoulder and wrist
 * angle (rad), finger-to-target x and y (m), shoulder and wrist velocity (rad/s), target x and y (m).
 * Errors: DN_EINVAL, DN_EBUFSIZE (n < state_dim), DN_ESTATE (no reset yet). */
DN_API dn_status dn_env_get_state(const dn_env* env, double* out, size_t n);

/* Copy the true state of the env's noise processes (noise_state_dim doubles) into out: for the DMC
 * variants, "background/frame_index" and "background/patch_mean" (0..255, the patch the noisy sensor
 * reads), "sensor/offset" (what the next control step adds to the task's reading: reacher distance in m,
 * cheetah speed in m/s, walker height in m), "jitter/x_px" and "jitter/y_px" (the camera translation).
 * Errors: DN_EINVAL (out NULL with a non-zero dimension), DN_EBUFSIZE, DN_ESTATE (no reset yet). */
DN_API dn_status dn_env_get_noise_state(const dn_env* env, double* out, size_t n);

/* Name of noise-state entry i (static for the env's lifetime), or NULL if i >= noise_state_dim. */
DN_API const char* dn_env_noise_state_name(const dn_env* env, size_t i);

DN_END_DECL

#endif /* DENOISE_ENV_H */
