/* denoise/analysis.h: the denoised representation for embedders, and the tools that measure it.
 *
 * - dn_agent_encode_sequence: the posterior x (signal), y and z (noise) features of every step of an
 *   observation + action sequence, as the agent filters it.
 * - dn_agent_decode: images decoded from chosen x/y/z features, e.g. Dec(x_t, y_0, z_0) (the signal
 *   alone: the noise latents frozen at the first step) and Dec(x_0, y_t, z_t) (the noise alone).
 *   For TIA, x is the task latent and y the distractor latent.
 * - dn_agent_decode_view: the images a model family shows each part with (Denoised MDP: the two decodes
 *   above; TIA: its task and distractor streams and the mask), named by dn_agent_decode_view_name.
 * - dn_probe_ridge: held-out R^2 of a ridge regression from features to targets (how much of the true
 *   agent state or of the noise state a latent holds).
 * - dn_plot_runs: learning curves of run directories as one PNG; dn_plot_curves: any named (x, y) curves.
 *
 * All buffers are caller-owned; the library keeps no pointer after a call returns. Functions taking a
 * const dn_agent* only read it: any number of threads may call them on one agent at the same time.
 * The others have no shared state and are thread-safe.
 */
#ifndef DENOISE_ANALYSIS_H
#define DENOISE_ANALYSIS_H

#include <stddef.h>
#include <stdint.h>

#include "agent.h"
#include "export.h"
#include "status.h"

DN_BEGIN_DECL

/* ---- Encoding and decoding ---- */

typedef struct dn_encode_params {
  uint32_t struct_size;   /* sizeof(dn_encode_params) */
  uint64_t seed;          /* random stream of the posterior samples (default 0) */
  int32_t posterior_mean; /* 0 (default): s is the posterior sample, as the agent sees it; 1: s is the posterior
                             mean (less noisy for probes; the filter still continues from the sample) */
} dn_encode_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_encode_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_encode_params_init_size(dn_encode_params* params, uint32_t struct_size);
#define dn_encode_params_init(params) ((void)dn_encode_params_init_size((params), (uint32_t)sizeof(dn_encode_params)))

/* Filter `steps` observations (obs: steps frames of obs_height*obs_width*obs_channels bytes, uint8 HWC,
 * obs_size bytes in all) from the zero state, as dn_agent_act does, and write the posterior features
 * of every step: x [steps, x_feature_dim] = [h^x, s^x], y [steps, y_feature_dim], z [steps,
 * z_feature_dim], row-major floats (x_n, y_n, z_n are the buffer lengths in floats). actions holds
 * steps * action_dim floats (action_count), row t being the action that led to observation t (a_{t-1});
 * row 0 is ignored, as an episode start has no previous action. y and z may be NULL (with 0 length) to
 * skip them, and must be when the agent has no such part (Dreamer: y_feature_dim = 0). params NULL =
 * defaults. Errors: DN_EINVAL (NULL agent/obs/actions/x, steps 0, action_count not steps*action_dim),
 * DN_EBUFSIZE (obs_size, x_n, y_n or z_n too small), DN_EVERSION (params->struct_size). */
DN_API dn_status dn_agent_encode_sequence(const dn_agent* agent, const uint8_t* obs, size_t obs_size, const float* actions,
                                          size_t action_count, size_t steps, const dn_encode_params* params, float* x,
                                          size_t x_n, float* y, size_t y_n, float* z, size_t z_n);

/* Decode `count` rows of features into count images (uint8 HWC of the agent's obs size, images_size bytes
 * at least count*obs_height*obs_width*obs_channels): the decoder's mean, +0.5, x255, rounded and clamped.
 * x holds count rows of x_feature_dim floats, y and z likewise (NULL with 0 when the agent has no such
 * part; required when it has). Any combination of features may be decoded, e.g. x of step t with y, z
 * of step 0. Errors: DN_EINVAL (NULL, count 0, a required part NULL), DN_EBUFSIZE. */
DN_API dn_status dn_agent_decode(const dn_agent* agent, const float* x, size_t x_n, const float* y, size_t y_n,
                                 const float* z, size_t z_n, size_t count, uint8_t* images, size_t images_size);

/* Added in 0.5.0. The agent's latent parts by name: the feature groups that x, y, z of the calls above hold, in order
 * (DN_LATENT_X = 0 is the signal). Denoised MDP: "x", "y" (and "z"); Dreamer: "x"; TIA: "task",
 * "distractor". dn_agent_feature_group_count is 0 for NULL or an agent with no world model;
 * dn_agent_feature_group_name is NULL past the last part. The strings live as long as the agent.
 * Thread-safe (read-only). */
DN_API int32_t dn_agent_feature_group_count(const dn_agent* agent);
DN_API const char* dn_agent_feature_group_name(const dn_agent* agent, int32_t part);

/* Added in 0.5.0. Decode views: images that show a part of the model alone, decoded from the features of one filtered
 * sequence (dn_agent_encode_sequence of an episode, rows in time order), beside dn_agent_decode's full
 * reconstruction. The model family defines them:
 * - Denoised MDP: "signal" = Dec(x_t, y_0, z_0) and "noise" = Dec(x_0, y_t, z_t), the held parts taken
 *   from row 0 of the sequence (the paper's visualisation); Dreamer: none;
 * - TIA: "signal" = the task decoder's image, "noise" = the distractor decoder's image (both before the
 *   mask composes them, as the paper shows TIA), "mask" (gray: 255 = all task image), "noise_only" =
 *   the distractor-only decoder's image.
 * count is 0 for NULL or an agent with no world model; name and label (a caption for a panel, e.g.
 * "signal x_t, y_0") are NULL past the last view and live as long as the agent. dn_agent_decode_view takes
 * x, y, z as dn_agent_decode does, steps rows each, and writes steps images of the same format. Errors:
 * DN_EINVAL (NULL, steps 0, a bad view index, a required part NULL, no world model), DN_EBUFSIZE.
 * Thread-safe for one agent (read-only). */
DN_API int32_t dn_agent_decode_view_count(const dn_agent* agent);
DN_API const char* dn_agent_decode_view_name(const dn_agent* agent, int32_t view);
DN_API const char* dn_agent_decode_view_label(const dn_agent* agent, int32_t view);
DN_API dn_status dn_agent_decode_view(const dn_agent* agent, int32_t view, const float* x, size_t x_n, const float* y,
                                      size_t y_n, const float* z, size_t z_n, size_t steps, uint8_t* images,
                                      size_t images_size);

/* ---- Linear probes ---- */

#define DN_SPLIT_TRAIN 0
#define DN_SPLIT_VALIDATION 1
#define DN_SPLIT_TEST 2

typedef struct dn_probe_params {
  uint32_t struct_size;   /* sizeof(dn_probe_params) */
  const int32_t* split;   /* rows entries of DN_SPLIT_*, or NULL: the rows in order, 60% / 20% / 20% */
  const double* lambdas;  /* ridge strengths to try (times the training row count, on standardised features),
                             or NULL: 1e-6, 1e-5, ..., 1e2 */
  size_t lambda_count;
} dn_probe_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_probe_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_probe_params_init_size(dn_probe_params* params, uint32_t struct_size);
#define dn_probe_params_init(params) ((void)dn_probe_params_init_size((params), (uint32_t)sizeof(dn_probe_params)))

typedef struct dn_probe_result {
  uint32_t struct_size;  /* sizeof(dn_probe_result), set by the caller */
  double r2_mean;        /* mean test R^2 over the target dims that vary in the test split (NaN if none) */
  double lambda;         /* the strength chosen on the validation split */
  int64_t train_rows, validation_rows, test_rows;
  int32_t dims_used;     /* target dims in r2_mean */
} dn_probe_result;

#define DN_PROBE_RESULT_INIT {sizeof(dn_probe_result), 0.0, 0.0, 0, 0, 0, 0}

/* Ridge regression from features [rows, feature_dim] (row-major floats) to targets [rows, target_dim]
 * (row-major doubles): features standardised and targets centred on the training rows, the lambda with
 * the best validation error refitted on train + validation, R^2 = 1 - SSE/SST per target dim on the test
 * rows (SST around their mean; NaN for a dim constant there). r2 (r2_n >= target_dim doubles) receives
 * the per-dim values and may be NULL. Errors: DN_EINVAL (NULL, fewer than 2 train / 1 validation / 2 test
 * rows, NaN inputs, a bad split entry, rows x feature_dim or rows x target_dim beyond the address space),
 * DN_EBUFSIZE (r2_n), DN_EVERSION, DN_ENOMEM (the working copies do not fit in memory). */
DN_API dn_status dn_probe_ridge(const float* features, size_t rows, size_t feature_dim, const double* targets,
                                size_t target_dim, const dn_probe_params* params, dn_probe_result* out, double* r2,
                                size_t r2_n);

/* ---- Plots ---- */

typedef struct dn_plot_params {
  uint32_t struct_size;       /* sizeof(dn_plot_params) */
  int32_t width, height;      /* pixels (default 1200 x 800) */
  const char* const* labels;  /* legend entries, run_count of them, or NULL: the run paths */
} dn_plot_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_plot_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_plot_params_init_size(dn_plot_params* params, uint32_t struct_size);
#define dn_plot_params_init(params) ((void)dn_plot_params_init_size((params), (uint32_t)sizeof(dn_plot_params)))

/* Draw the learning curves of run_count run directories (their metrics.jsonl) into one PNG at out_png:
 * eval return mean with the min-max band of the test episodes, train/loss/obs, train/loss/reward,
 * train/loss/kl_x and train/loss/kl_y against env steps, one colour per run and a legend. The trainer
 * writes the same plot for its own run to RUN/plot.png at every test round. Errors: DN_EINVAL,
 * DN_ENOTFOUND (no metrics.jsonl), DN_EIO (cannot write out_png), DN_EVERSION. */
DN_API dn_status dn_plot_runs(const char* const* run_dirs, size_t run_count, const char* out_png,
                              const dn_plot_params* params);

/* One named curve of a dn_plot_curves panel: count points (x[i], y[i]), borrowed during the call. */
typedef struct dn_plot_curve {
  uint32_t struct_size; /* sizeof(dn_plot_curve) */
  const char* label;    /* legend entry (NULL: "") */
  const double* x;
  const double* y;
  size_t count;
} dn_plot_curve;

#define DN_PLOT_CURVE_INIT {sizeof(dn_plot_curve), NULL, NULL, NULL, 0}

/* Draw curve_count curves against a shared x axis in one panel with a legend, as a PNG at out_png: title
 * over the panel, x_label (NULL: "") under its x axis. log_y non-zero draws y on a log scale (points
 * with y <= 0 are left out); non-finite points are always left out. params: width and height (labels
 * unused); NULL means 900 x 600. Errors: DN_EINVAL (NULL, curve_count 0, a curve with count > 0 and NULL
 * x or y, bad size), DN_EIO (cannot write out_png), DN_EVERSION. */
DN_API dn_status dn_plot_curves(const dn_plot_curve* curves, size_t curve_count, const char* title, const char* x_label,
                                int32_t log_y, const char* out_png, const dn_plot_params* params);

DN_END_DECL

#endif /* DENOISE_ANALYSIS_H */
