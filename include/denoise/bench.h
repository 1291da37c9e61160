/* denoise/bench.h: benchmarks of the neural-network engine and of one training iteration.
 *
 * Each benchmark times one piece of work `repeats` times after one untimed warm-up and reports the median
 * through a row callback, one row per configuration. Times are wall-clock milliseconds on `threads`
 * worker threads. The numbers depend on the machine and its load: compare only figures taken side by
 * side in one run (the `denoise bench` tool interleaves ours with the PyTorch reference).
 *
 * Thread-safety: a benchmark call sets the library's worker-thread count for the calling process; do not
 * run two benchmarks, or a benchmark and a trainer, at the same time.
 *
 * Basic use:
 *   static int32_t print_row(const dn_bench_row* row, void* user) {
 *     printf("%s %lld frames: %.1f ms\n", row->name, (long long)row->frames, row->ms);
 *     return 0;
 *   }
 *   dn_bench_nn_params p;
 *   dn_bench_nn_params_init(&p);
 *   p.threads = 2;
 *   if (dn_bench_nn_run(&p, print_row, NULL) != DN_OK) puts(dn_last_error());
 */
#ifndef DENOISE_BENCH_H
#define DENOISE_BENCH_H

#include <stddef.h>
#include <stdint.h>

#include "export.h"
#include "status.h"

DN_BEGIN_DECL

/* One measured configuration. Passed to the row callback; name is borrowed for the callback's duration.
 * Fields that do not apply to a row are 0. */
typedef struct dn_bench_row {
  uint32_t struct_size;
  const char* name;     /* "encoder_decoder_fwd_bwd", "gru_mlp_fwd_bwd", "matmul_1024", "model_update",
                           "policy_update", "latent_sac_update", "state_sac_update" */
  int64_t frames;       /* frames (images or sequence steps) per timed run: batch * chunk for training rows
                           (SAC rows: steps of the batch, (chunk - 1) * batch transitions) */
  int32_t threads;      /* worker threads */
  int32_t batch;        /* training rows: chunks per batch B */
  int32_t chunk;        /* training rows: steps per chunk L */
  int32_t repeats;      /* timed runs behind the median */
  double ms;            /* median wall-clock milliseconds of one run */
  double ms_min;        /* fastest run */
  double gflops;        /* flops / median time, in GFLOP/s */
  double peak_rss_mb;   /* peak resident set of this process so far (VmHWM), MiB; 0 if unavailable */
  /* Appended in 0.3.0 (struct_size tells whether a row has them): the roofline. */
  double flops;         /* FLOPs of one run: 2*m*n*k of every matrix product it runs (dense layers, GRU gates,
                           the GEMM inside each convolution; forward and backward), counted from the operand
                           shapes. Elementwise work, im2col and reductions are not counted. */
  double peak_gflops;   /* this machine's fp32 GEMM peak on `threads` threads, measured by the same call before
                           its rows: the best GFLOP/s of square products with n = 1024 and 2048 through the
                           GEMM the library's ops use (oneDNN's sgemm where built with it, else Eigen's) */
  double peak_fraction; /* gflops / peak_gflops: the share of the GEMM peak this row reaches */
  const char* cpu_model; /* /proc/cpuinfo "model name", or ""; borrowed for the callback's duration */
} dn_bench_row;

/* Called once per row, in order. Return 0 to continue, non-zero to stop (the call then returns
 * DN_EABORTED). Must not throw or longjmp through the library. */
typedef int32_t (*dn_bench_row_fn)(const dn_bench_row* row, void* user_data);

/* Rows of dn_bench_nn_run, as bits of dn_bench_nn_params.rows. */
#define DN_BENCH_NN_ENCODER_DECODER 1u /* "encoder_decoder_fwd_bwd": conv encoder + decoder, one row per frame count */
#define DN_BENCH_NN_GRU_MLP 2u         /* "gru_mlp_fwd_bwd": the x/y RSSM GRU/MLP stack, batch x length steps */
#define DN_BENCH_NN_MATMUL 4u          /* "matmul_1024": a plain 1024^3 matmul through the ops' GEMM */
#define DN_BENCH_NN_ALL 7u

/* Options of dn_bench_nn_run. Initialise with dn_bench_nn_params_init, then change fields. */
typedef struct dn_bench_nn_params {
  uint32_t struct_size;
  int32_t threads;            /* worker threads; default 2 */
  int32_t repeats;            /* timed runs per row (the median is reported); default 5 */
  uint32_t rows;              /* DN_BENCH_NN_* bits; default DN_BENCH_NN_ALL */
  const int64_t* frames;      /* Nullable: encoder+decoder frame counts (borrowed during the call);
                                 NULL means {2500, 512} */
  size_t frames_count;        /* entries of frames */
  int32_t sequence_batch;     /* GRU/MLP stack batch; default 50 */
  int32_t sequence_length;    /* GRU/MLP stack length; default 50 */
} dn_bench_nn_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_bench_nn_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_bench_nn_params_init_size(dn_bench_nn_params* params, uint32_t struct_size);
#define dn_bench_nn_params_init(params) ((void)dn_bench_nn_params_init_size((params), (uint32_t)sizeof(dn_bench_nn_params)))

/* Forward + backward of the 64x64 conv encoder and decoder (algorithm.md §1.5-1.6) on each frame count,
 * the GRU/MLP stack, and a plain matmul; one row each through on_row (not NULL). The GEMM peak of the
 * rows' roofline fields is measured first (about a second). params may be NULL
 * (defaults). Errors: DN_EINVAL (on_row NULL, threads < 1, repeats < 1, a frame count < 1), DN_EVERSION
 * (unknown struct_size), DN_ENOMEM, DN_EABORTED (on_row returned non-zero). */
DN_API dn_status dn_bench_nn_run(const dn_bench_nn_params* params, dn_bench_row_fn on_row, void* user_data);

/* Rows of dn_bench_train_run, as bits of dn_bench_train_params.rows. */
#define DN_BENCH_TRAIN_MODEL 1u  /* "model_update": world-model forward, backward, clip and Adam */
#define DN_BENCH_TRAIN_POLICY 2u /* "policy_update": 15-step imagination from every posterior state, actor and value updates */
#define DN_BENCH_TRAIN_ALL 3u    /* the two rows of a training iteration (the default); the SAC rows are opt-in */
/* Added in 0.4.0: one SAC update on a fixed synthetic batch, as the trainer runs it (Q, actor and temperature
 * Adam steps, Polyak targets per the config's interval). */
#define DN_BENCH_TRAIN_LATENT_SAC 4u /* "latent_sac_update": policy.kind=sac on the preset's world model, on
                                        batch x chunk signal features (N(0, 1)) and actions; the rewards are
                                        the family's r_x of the next features, computed inside the update */
#define DN_BENCH_TRAIN_STATE_SAC 8u  /* "state_sac_update": the state-SAC config of `--model state` for the
                                        preset (paper: 2 x 1024, batch 1024; others: 2 x 256, batch 256; chunk
                                        2; batch and chunk override them) on env states of state_dim values */
/* Added in 0.8.0: one update of a model-free pixel baseline (its `--model curl` / `--model dbc` config for the
 * preset; batch overrides B) on B transitions of random 3-frame stacks at its render size. */
#define DN_BENCH_TRAIN_CURL 16u /* "curl_update": CURL (100x100 stacks cropped to 84, contrastive step) */
#define DN_BENCH_TRAIN_DBC 32u  /* "dbc_update": DBC (84x84 stacks, transition, reward and bisimulation losses) */
#define DN_BENCH_TRAIN_PISAC 64u /* "pisac_update": PI-SAC (windows of 5 84x84 stacks, SAC and CEB steps) */

/* Options of dn_bench_train_run. Initialise with dn_bench_train_params_init, then change fields. */
typedef struct dn_bench_train_params {
  uint32_t struct_size;
  const char* preset;     /* Nullable: configuration preset for the networks ("paper", "quick", "debug");
                             NULL means "paper" */
  const char* model;      /* Nullable: "denoised" (default), "dreamer" or "tia" (TIA's two latent MDPs and
                             its four model-side Adams; model_update includes the adversarial head's
                             model.tia.reward_opt_iters inner steps) */
  int32_t batch;          /* chunks per batch B; <= 0 takes the preset's */
  int32_t chunk;          /* steps per chunk L; <= 0 takes the preset's */
  int32_t action_dim;     /* action dimension of the synthetic batches; default 6 (cheetah, walker) */
  int32_t threads;        /* worker threads; default 2 */
  int32_t repeats;        /* timed updates per row (the median is reported); default 3 */
  uint32_t rows;          /* DN_BENCH_TRAIN_* bits; default DN_BENCH_TRAIN_ALL */
  uint64_t seed;          /* seed of the weights and the synthetic uint8 batches; default 0 */
  int32_t release_grads;  /* 1 (default): recycle intermediate gradient buffers during backward (lower peak
                             memory, same results); 0: keep every gradient until the next update */
  const char* const* settings; /* Nullable: settings_count "key=value" config settings (as dn_trainer_params),
                                  applied after batch and chunk, e.g. "model.cnn_depth=16" */
  size_t settings_count;
  /* Appended in 0.4.0 (a struct of 0.3's size, without it, is still accepted and means the default): */
  int32_t state_dim;      /* DN_BENCH_TRAIN_STATE_SAC: length of the synthetic env states; default 17 (cheetah) */
} dn_bench_train_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_bench_train_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_bench_train_params_init_size(dn_bench_train_params* params, uint32_t struct_size);
#define dn_bench_train_params_init(params) ((void)dn_bench_train_params_init_size((params), (uint32_t)sizeof(dn_bench_train_params)))

/* One world-model update and one policy update on synthetic uint8 batches of batch x chunk frames (64x64),
 * and the SAC updates rows selects, timed as in training; one row each through on_row (not NULL), in the
 * order of their bits. The GEMM peak of the rows' roofline
 * fields is measured first (about a second; VmHWM restarts after it). peak_rss_mb is the process's VmHWM after
 * the row, so run one configuration per process to attribute it (a policy row run alone restarts VmHWM
 * after the untimed forward pass that makes its start states). params may be NULL (defaults). Errors:
 * DN_EINVAL (on_row NULL, bad sizes, unknown preset or model, a bad setting: the message names the key), DN_EVERSION, DN_ENOMEM, DN_EABORTED. */
DN_API dn_status dn_bench_train_run(const dn_bench_train_params* params, dn_bench_row_fn on_row, void* user_data);

/* Writes the input of the PyTorch reference (bench/torch/denoise_torch.py, installed under
 * share/denoise/torch) for the configuration of params (repeats and release_grads are ignored) to
 * the safetensors file `path` (not NULL; replaced if it exists): the networks' parameters before and after
 * one world-model update and one policy update run as dn_bench_train_run times them, the synthetic batch,
 * the policy's start states, and as metadata the resolved config, the seed of the noise stream and our
 * loss terms and gradient norms. The reference checks its own losses against these and times its updates
 * on the same case. Added in 0.3.0. Since 0.4.0, rows with one SAC bit alone (DN_BENCH_TRAIN_LATENT_SAC or
 * DN_BENCH_TRAIN_STATE_SAC) writes that row's case instead, for bench/torch/sac_torch.py: the networks
 * before and after one SAC update, its batch and our SAC losses (metadata "case" is the row's name); other
 * rows values write the case above. Since 0.8.0, one pixel-baseline bit alone (DN_BENCH_TRAIN_CURL,
 * DN_BENCH_TRAIN_DBC or DN_BENCH_TRAIN_PISAC) writes that row's case, for bench/torch/pixel_torch.py: the
 * networks before and after one update, its batch (the stacks as uint8) and every metric of the update. The model-update case also records every loss term of the family's
 * update as metadata "model.terms.<name>" and the family as "model.family"; a TIA case ("tia") is the input
 * of bench/torch/tia_torch.py. Errors: as dn_bench_train_run, DN_EINVAL for a SAC or pixel-baseline bit
 * together with another bit, and DN_EIO when the file cannot be written. Not thread-safe with other benchmark calls (it
 * sets the worker-thread count). */
DN_API dn_status dn_bench_train_write_case(const dn_bench_train_params* params, const char* path);

DN_END_DECL

#endif /* DENOISE_BENCH_H */
