/* denoise/regress.h: the joint-position regression experiment of Denoised MDP (paper §5.1, Figure 5).
 *
 * Labelled frames are collected from an env (label = the first label_dims values of dn_env_get_state,
 * the joint positions, or label_dims values from label_offset), and a conv encoder plus a 3-layer MLP head is trained to predict them from single
 * frames: either fine-tuning a trained run's encoder (or a pretrained encoder run of dn_pretrain_run, below)
 * or from random weights. The test MSE over training shows how much a representation helps a non-control task.
 *
 * Protocol:
 * - Data: episodes played in turn by a mix of policies, each contributing an equal share: uniform random
 *   actions; temporally correlated random actions a_t = clip(0.9 a_{t-1} + 0.3 n, -1, 1); and, when
 *   encoder_run was trained on env_id and use_agent_policy is set, the run's policy with its training
 *   exploration noise. Every frame_stride-th frame of an episode is kept. Training and test frames come
 *   from disjoint env seeds, all derived from `seed` (lib/regress/regress.h lists the streams).
 * - Model: the world model's conv encoder, then Linear(E, hidden) ELU Linear(hidden, hidden) ELU
 *   Linear(hidden, label_dims); encoder and head are trained together.
 * - Loss: MSE on labels standardized with the training set's per-dim mean and std. Reported MSEs are in
 *   label units, averaged over the label dims.
 * - Adam (lr 8e-5, betas 0.9/0.999, eps 1e-8), L2 weight decay as torch.optim.Adam: 3e-5 when fine-tuning,
 *   0 from scratch (the paper's choice); minibatches drawn without replacement from a reshuffle of the
 *   training set each epoch.
 * Results are deterministic for a seed and a thread count.
 *
 * Thread-safety: a call sets the library's worker-thread count for the calling process; do not run it
 * at the same time as a trainer or a benchmark.
 *
 * Basic use:
 *   dn_regress_params p;
 *   dn_regress_params_init(&p);
 *   p.env_id = "reacher_easy"; p.label_dims = 2; p.encoder_run = "runs/r1";
 *   size_t points = 0;
 *   dn_regress_curve_points(&p, &points);
 *   int64_t* steps = malloc(points * sizeof *steps);
 *   double* test_mse = malloc(points * sizeof *test_mse);
 *   dn_regress_result r = DN_REGRESS_RESULT_INIT;
 *   if (dn_regress_run(&p, NULL, NULL, &r, steps, test_mse, NULL, points, NULL, 0) != DN_OK)
 *     puts(dn_last_error());
 */
#ifndef DENOISE_REGRESS_H
#define DENOISE_REGRESS_H

#include <stddef.h>
#include <stdint.h>

#include "export.h"
#include "status.h"

DN_BEGIN_DECL

/* Options of dn_regress_run. Initialise with dn_regress_params_init, then change fields. */
typedef struct dn_regress_params {
  uint32_t struct_size;      /* sizeof(dn_regress_params) */
  const char* env_id;        /* Nullable: the env to label frames of; NULL means "desk_tv_green_hue_noisy" */
  const char* encoder_run;   /* Nullable: a run, checkpoint or encoder-run (dn_pretrain_run) directory; its
                                encoder is fine-tuned (or, with scratch, only its architecture is used) */
  int32_t scratch;           /* 1: random encoder weights; 0 (default): fine-tune encoder_run's encoder.
                                One of encoder_run or scratch is required. */
  const char* preset;        /* Nullable: the architecture preset ("paper", "quick", "debug") of a scratch
                                encoder without encoder_run; NULL means "paper" */
  int64_t train_size;        /* training frames; default 5000 */
  int64_t test_size;         /* test frames; default 1000 */
  int32_t label_dims;        /* K: labels are state[label_offset, label_offset + K); default 9 (the desk arm's
                                joint positions) */
  int32_t label_offset;      /* first state value labelled; default 0 */
  int64_t steps;             /* training steps (minibatches); default 5000 */
  int64_t eval_every;        /* test MSE every this many steps (and at step 0 and the last); default 250 */
  int32_t batch;             /* frames per minibatch; default 32 */
  int32_t hidden;            /* units of the head's two hidden layers; default 256 */
  double lr;                 /* Adam learning rate; default 8e-5 */
  double weight_decay;       /* < 0 (default -1): 3e-5 when fine-tuning, 0 from scratch */
  int32_t frame_stride;      /* keep every this-many-th frame of an episode; default 5 */
  int32_t use_agent_policy;  /* 1 (default): encoder_run's policy joins the data mix if it was trained on
                                env_id; 0: the two random policies only */
  uint64_t seed;             /* root of every random choice; default 0 */
  int32_t threads;           /* worker threads; default 1 */
  int32_t padding_0_1;       /* the 0.1 struct's tail padding, never read (0.9 names it) */
  /* Since 0.9. */
  int32_t frames;            /* frames per sample, default 1: a single-frame encoder sees each of them (its
                                features concatenated); 3: the stacks of a pixel baseline's run (CURL, DBC,
                                PI-SAC; required for them, whose stack encoder reads its own render size) */
  int32_t reserved_0_9;      /* 0 */
} dn_regress_params;

/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_regress_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_regress_params_init_size(dn_regress_params* params, uint32_t struct_size);
#define dn_regress_params_init(params) ((void)dn_regress_params_init_size((params), (uint32_t)sizeof(dn_regress_params)))

/* What dn_regress_run reports. Set struct_size (DN_REGRESS_RESULT_INIT); the call fills the rest. */
typedef struct dn_regress_result {
  uint32_t struct_size;       /* sizeof(dn_regress_result), set by the caller */
  size_t points;              /* evaluation points (rows written into the curve arrays) */
  double final_train_mse;     /* the whole training set after the last step */
  double final_test_mse;      /* the test set after the last step (the curve's last point) */
  double baseline_test_mse;   /* predicting the training-label mean on the test set: "learned nothing" */
  int64_t train_rows, test_rows;
  int32_t label_dims;
  int32_t policies;           /* policies in the data mix: 2 (random ones) or 3 (with the run's) */
  int32_t fine_tuned;         /* 1 when the encoder started from encoder_run's weights */
  int32_t image_size;         /* frame side in pixels */
  double weight_decay;        /* the weight decay used */
  int64_t encoder_parameters, head_parameters, embedding_size;
  double collect_seconds, train_seconds; /* wall clock of the data collection and of the training */
} dn_regress_result;

#define DN_REGRESS_RESULT_INIT {sizeof(dn_regress_result), 0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0.0, 0, 0, 0, 0.0, 0.0}

/* Progress of a run, passed to the callback (borrowed for the call's duration). */
#define DN_REGRESS_COLLECT 0 /* collecting frames: frames of frames_total of the set `set` (0 train, 1 test) */
#define DN_REGRESS_TRAIN 1   /* an evaluation point: step of steps_total, train_mse, test_mse */

typedef struct dn_regress_progress {
  uint32_t struct_size;
  int32_t phase;          /* DN_REGRESS_COLLECT or DN_REGRESS_TRAIN */
  int32_t set;
  int64_t frames, frames_total;
  int64_t step, steps_total;
  double train_mse;       /* mean minibatch MSE (label units) since the previous point; NaN at step 0 */
  double test_mse;        /* test-set MSE (label units, mean over the label dims) */
} dn_regress_progress;

/* Called after every collected episode and at every evaluation point. Return 0 to continue, non-zero
 * to stop (dn_regress_run then returns DN_EABORTED). Must not throw or longjmp through the library. */
typedef int32_t (*dn_regress_progress_fn)(const dn_regress_progress* progress, void* user_data);

/* The number of evaluation points a run with these options reports: step 0, every eval_every steps,
 * and the last step. Errors: DN_EINVAL (NULL, eval_every < 1, steps < 0), DN_EVERSION. */
DN_API dn_status dn_regress_curve_points(const dn_regress_params* params, size_t* points);

/* Run the experiment. The curve goes into caller arrays of curve_n entries each (see
 * dn_regress_curve_points): steps (training steps of each point), test_mse and train_mse (see
 * dn_regress_progress); any of them may be NULL. test_mse_per_dim (NULL, or per_dim_n >= label_dims)
 * receives the final test MSE of each label dim. progress may be NULL. params NULL = defaults.
 * Errors: DN_EINVAL (bad options, neither encoder_run nor scratch, the env's state shorter than
 * label_offset + label_dims, its image size not the encoder's, batch > train_size), DN_ENOTFOUND (env id, run),
 * DN_EBUFSIZE (curve_n or per_dim_n too small; checked before any work), DN_EVERSION, DN_EABORTED. */
DN_API dn_status dn_regress_run(const dn_regress_params* params, dn_regress_progress_fn progress, void* user_data,
                                dn_regress_result* out, int64_t* steps, double* test_mse, double* train_mse,
                                size_t curve_n, double* test_mse_per_dim, size_t per_dim_n);

/* ---- Contrastive pretraining (since 0.9): the regression's general image-representation row ----
 *
 * dn_pretrain_run trains the world-model conv encoder of a preset with the Alignment + Uniformity loss
 * (Wang & Isola 2020: L_align(alpha = 2) + (L_uniform(t = 2)(f(x)) + L_uniform(t = 2)(f(y))) / 2 on
 * L2-normalised 128-d projections of two augmented views x, y of each frame, the STL-10 augmentations:
 * random resized crop (area 0.08-1, aspect 3/4-4/3, resized back to the frame size), horizontal flip,
 * colour jitter 0.4/0.4/0.4/0.4, grayscale p 0.2), by SGD (momentum, weight decay, lr x 0.1 at 155/200,
 * 170/200 and 185/200 of the steps), on frames of env_id collected as the regression's training sets are
 * (its two random policies, on env seeds of their own). It writes an encoder run into out_dir:
 * out_dir/pretrain.json (options, loss curve, timings) and out_dir/encoder.safetensors (written last, by a
 * rename: its presence marks a finished run), which dn_regress_params.encoder_run accepts like a trained
 * run (fine-tuned with weight decay 3e-5; the data mix has no agent policy). lib/regress/align_uniform.h
 * gives the details and our choices where the paper gives none. Deterministic for a seed and a thread
 * count. Thread-safety: as dn_regress_run.
 */
typedef struct dn_pretrain_params {
  uint32_t struct_size;   /* sizeof(dn_pretrain_params) */
  const char* method;     /* Nullable: NULL means "align_uniform", the only method */
  const char* env_id;     /* Nullable: NULL means "desk_tv_green_hue_noisy" */
  const char* out_dir;    /* required: created if absent; must not hold an encoder run already */
  const char* preset;     /* Nullable: the encoder's sizes, this preset's conv encoder for env_id ("paper",
                             "quick", "debug"); NULL means "paper" */
  int64_t samples;        /* frames collected; default 10000 (the paper: 10^6) */
  int32_t frame_stride;   /* keep every this-many-th frame of an episode; default 5 */
  int32_t batch;          /* frames per minibatch (2 views each); default 128 (the recipe: 768) */
  int64_t steps;          /* SGD steps; default 1000 */
  double lr;              /* SGD learning rate; < 0 (default -1): 0.12 x batch / 256, the recipe's scaling */
  double momentum;        /* default 0.9 */
  double weight_decay;    /* default 1e-4 */
  int64_t log_every;      /* a curve point (mean loss terms since the last) every this many steps; default 50 */
  uint64_t seed;          /* root of every random choice; default 0 */
  int32_t threads;        /* worker threads of the training (collection uses one); default 1 */
  int32_t reserved_0_9;   /* 0 */
} dn_pretrain_params;

/* The defaults for a struct of struct_size bytes (see dn_regress_params_init_size). Errors: DN_EINVAL
 * (NULL), DN_EVERSION (a size no release had). */
DN_API dn_status dn_pretrain_params_init_size(dn_pretrain_params* params, uint32_t struct_size);
#define dn_pretrain_params_init(params) ((void)dn_pretrain_params_init_size((params), (uint32_t)sizeof(dn_pretrain_params)))

/* What dn_pretrain_run reports. Set struct_size (DN_PRETRAIN_RESULT_INIT); the call fills the rest. */
typedef struct dn_pretrain_result {
  uint32_t struct_size;        /* sizeof(dn_pretrain_result), set by the caller */
  int32_t image_size;          /* frame side in pixels */
  int64_t frames, steps;
  int64_t cnn_depth, embedding_size;           /* the encoder's sizes */
  int64_t encoder_parameters, projection_parameters;
  double lr;                   /* the initial learning rate */
  double final_loss, final_align, final_uniform; /* the last curve point's */
  double collect_seconds, train_seconds;       /* wall clock */
} dn_pretrain_result;
#define DN_PRETRAIN_RESULT_INIT {sizeof(dn_pretrain_result), 0, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}

#define DN_PRETRAIN_COLLECT 0 /* collecting frames: frames of frames_total */
#define DN_PRETRAIN_TRAIN 1   /* a curve point: step of steps_total, the loss terms, lr */
typedef struct dn_pretrain_progress {
  uint32_t struct_size;
  int32_t phase;          /* DN_PRETRAIN_COLLECT or DN_PRETRAIN_TRAIN */
  int64_t frames, frames_total;
  int64_t step, steps_total;
  double loss, align, uniform; /* means over the minibatches since the previous point */
  double lr;              /* the last step's learning rate */
} dn_pretrain_progress;

/* Called after every collected episode and at every curve point. Return 0 to continue, non-zero to stop
 * (dn_pretrain_run then returns DN_EABORTED and writes no encoder run). Must not throw or longjmp. */
typedef int32_t (*dn_pretrain_progress_fn)(const dn_pretrain_progress* progress, void* user_data);

/* The number of curve points a run with these options reports: every log_every steps and the last.
 * Errors: DN_EINVAL (NULL, steps < 1, log_every < 1), DN_EVERSION. */
DN_API dn_status dn_pretrain_curve_points(const dn_pretrain_params* params, size_t* points);

/* Run the pretraining and write the encoder run. The curve goes into caller arrays of curve_n entries each
 * (any may be NULL): steps, loss, align, uniform. progress and out may be NULL.
 * Errors: DN_EINVAL (NULL params, no out_dir, bad options, an unknown method, out_dir already an encoder
 * run, batch > samples, non-square frames), DN_ENOTFOUND (env id), DN_EIO (out_dir not writable),
 * DN_EBUFSIZE (curve_n too small; checked before any work), DN_EVERSION, DN_EABORTED, DN_EINTERNAL (the loss
 * became non-finite: the message suggests a smaller lr). */
DN_API dn_status dn_pretrain_run(const dn_pretrain_params* params, dn_pretrain_progress_fn progress, void* user_data,
                                 dn_pretrain_result* out, int64_t* steps, double* loss, double* align,
                                 double* uniform, size_t curve_n);

DN_END_DECL

#endif /* DENOISE_REGRESS_H */
