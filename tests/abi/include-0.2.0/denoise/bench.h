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
                           "policy_update" */
  int64_t frames;       /* frames (images or sequence steps) per timed run: batch * chunk for training rows */
  int32_t threads;      /* worker threads */
  int32_t batch;        /* training rows: chunks per batch B */
  int32_t chunk;        /* training rows: steps per chunk L */
  int32_t repeats;      /* timed runs behind the median */
  double ms;            /* median wall-clock milliseconds of one run */
  double ms_min;        /* fastest run */
  double gflops;        /* analytic FLOPs / median time, or 0 where not computed */
  double peak_rss_mb;   /* peak resident set of this process so far (VmHWM), MiB; 0 if unavailable */
} dn_bench_row;

/* Called once per row, in order. Return 0 to continue, non-zero to stop (the call then returns
 * DN_EABORTED). Must not throw or longjmp through the library. */
typedef int32_t (*dn_bench_row_fn)(const dn_bench_row* row, void* user_data);

/* Rows of dn_bench_nn_run, as bits of dn_bench_nn_params.rows. */
#define DN_BENCH_NN_ENCODER_DECODER 1u /* "encoder_decoder_fwd_bwd": conv encoder + decoder, one row per frame count */
#define DN_BENCH_NN_GRU_MLP 2u         /* "gru_mlp_fwd_bwd": the x/y RSSM GRU/MLP stack, batch x length steps */
#define DN_BENCH_NN_MATMUL 4u          /* "matmul_1024": a plain 1024^3 Eigen matmul (the machine's GEMM yardstick) */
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

/* Set params to the defaults (struct_size included). */
DN_API void dn_bench_nn_params_init(dn_bench_nn_params* params);

/* Forward + backward of the 64x64 conv encoder and decoder (algorithm.md §1.5-1.6) on each frame count,
 * the GRU/MLP stack, and a plain matmul; one row each through on_row (not NULL). params may be NULL
 * (defaults). Errors: DN_EINVAL (on_row NULL, threads < 1, repeats < 1, a frame count < 1), DN_EVERSION
 * (unknown struct_size), DN_ENOMEM, DN_EABORTED (on_row returned non-zero). */
DN_API dn_status dn_bench_nn_run(const dn_bench_nn_params* params, dn_bench_row_fn on_row, void* user_data);

/* Rows of dn_bench_train_run, as bits of dn_bench_train_params.rows. */
#define DN_BENCH_TRAIN_MODEL 1u  /* "model_update": world-model forward, backward, clip and Adam */
#define DN_BENCH_TRAIN_POLICY 2u /* "policy_update": 15-step imagination from every posterior state, actor and value updates */
#define DN_BENCH_TRAIN_ALL 3u

/* Options of dn_bench_train_run. Initialise with dn_bench_train_params_init, then change fields. */
typedef struct dn_bench_train_params {
  uint32_t struct_size;
  const char* preset;     /* Nullable: configuration preset for the networks ("paper", "quick", "debug");
                             NULL means "paper" */
  const char* model;      /* Nullable: "denoised" (default) or "dreamer" */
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
} dn_bench_train_params;

/* Set params to the defaults (struct_size included). */
DN_API void dn_bench_train_params_init(dn_bench_train_params* params);

/* One world-model update and one policy update on synthetic uint8 batches of batch x chunk frames (64x64),
 * timed as in training; one row each through on_row (not NULL). peak_rss_mb is the process's VmHWM after
 * the row, so run one configuration per process to attribute it (a policy row run alone restarts VmHWM
 * after the untimed forward pass that makes its start states). params may be NULL (defaults). Errors:
 * DN_EINVAL (on_row NULL, bad sizes, unknown preset or model, a bad setting: the message names the key), DN_EVERSION, DN_ENOMEM, DN_EABORTED. */
DN_API dn_status dn_bench_train_run(const dn_bench_train_params* params, dn_bench_row_fn on_row, void* user_data);

DN_END_DECL

#endif /* DENOISE_BENCH_H */
