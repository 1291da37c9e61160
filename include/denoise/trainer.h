/* denoise/trainer.h: train a Denoised MDP (or Dreamer) world model and policy online, from pixels.
 *
 * A trainer owns an environment, the networks, their optimisers, a replay buffer and (optionally) a run
 * directory with config.toml, metrics.jsonl, replay episodes and checkpoints. Creating a trainer on a run
 * directory that holds a checkpoint resumes it; a checkpoint made with a different config is refused
 * (DN_EINVAL, the message lists the keys). Runs stop and checkpoint only at episode boundaries, so a
 * resumed run continues exactly as an uninterrupted one (same seed, same thread count).
 *
 * Thread-safety: a dn_trainer is used by one thread at a time; it uses `threads` worker threads inside.
 */
#ifndef DENOISE_TRAINER_H
#define DENOISE_TRAINER_H

#include <stddef.h>
#include <stdint.h>

#include "export.h"
#include "status.h"

DN_BEGIN_DECL

typedef struct dn_trainer dn_trainer;

/* A list of named numbers ("env_steps", "train/loss/obs", "eval/return_mean", ...). Borrowed from the
 * object that returned it: valid until that object's next mutating call or its destruction. */
typedef struct dn_metrics dn_metrics;

DN_API size_t dn_metrics_count(const dn_metrics* metrics);
/* Name of entry i (NULL if out of range) and its value (NaN if out of range). */
DN_API const char* dn_metrics_name(const dn_metrics* metrics, size_t i);
DN_API double dn_metrics_value(const dn_metrics* metrics, size_t i);
/* The value named `name`, or `fallback` if absent. */
DN_API double dn_metrics_find(const dn_metrics* metrics, const char* name, double fallback);

/* Called after every logged step (each episode end, training round and test round) with its metrics.
 * Return 0 to continue, non-zero to stop: the run then ends at the current episode's end with a
 * checkpoint and dn_trainer_run returns DN_EABORTED. Must not throw or longjmp through the library. */
typedef int32_t (*dn_progress_fn)(const dn_metrics* metrics, void* user_data);

typedef struct dn_trainer_params {
  uint32_t struct_size;
  const char* preset;               /* "paper", "quick" or "debug"; NULL means "quick" (as `denoise train`) */
  const char* model;                /* Nullable: "denoised", "dreamer", "tia" or "state" (applied after the preset) */
  const char* config_file;          /* Nullable: a TOML file merged after the preset and model */
  const char* const* settings;      /* Nullable: settings_count "key=value" strings, applied last */
  size_t settings_count;
  const char* env_id;               /* Nullable: overrides env.id */
  int64_t seed;                     /* >= 0 overrides train.seed; -1 keeps the config's */
  const char* run_dir;              /* Nullable: no files are written without one */
  int32_t threads;                  /* worker threads, default 1 (per process in a distributed run) */
  /* Since 0.8. Nullable: how the run finds its peer processes. NULL or "none": one process. "mpi":
   * MPI_COMM_WORLD (the process must be started by mpirun or srun; one process without a launcher).
   * "auto" (what `denoise train` passes): "mpi" when an MPI launcher started this process, else "none".
   * With N processes every trainer call below is collective (all ranks make it, in the same order); the
   * run is one run of train.batch_size rows per update (batch_size / N per process: it must divide), env
   * steps count over all processes, rank 0 writes the run directory's config, metrics, plots and
   * checkpoints (RUN must be on a filesystem every process shares) and progress is called on rank 0
   * only. Same N and threads per process: same bytes. A build without MPI answers "mpi" with DN_EINVAL.
   * After an error in a distributed run, end the process: the others wait in their next collective until
   * the launcher ends the job (this process then skips MPI's orderly shutdown). */
  const char* distributed;
} dn_trainer_params;

/* Defaults: preset "quick" (the CLI's default; "paper" before 0.3), everything else NULL/0, seed -1, threads 1,
 * distributed NULL (one process). */
/* The defaults for a struct of struct_size bytes (that many are written, struct_size set to it): a
 * size of an older release gets that release's fields. Errors: DN_EINVAL (NULL), DN_EVERSION (a size
 * no release had). dn_trainer_params_init(params) passes the caller's sizeof (since 0.7: denoise.h, "Struct sizes"). */
DN_API dn_status dn_trainer_params_init_size(dn_trainer_params* params, uint32_t struct_size);
#define dn_trainer_params_init(params) ((void)dn_trainer_params_init_size((params), (uint32_t)sizeof(dn_trainer_params)))

/* Build the configuration (preset <- model <- config_file <- settings), the env and the networks, and
 * resume from run_dir's latest checkpoint if there is one. Errors: DN_EINVAL (bad preset, unknown key,
 * bad value: the message names the key; a checkpoint with another config), DN_ENOTFOUND (env id,
 * config file), DN_EFORMAT (TOML syntax, corrupt checkpoint), DN_EIO, DN_EVERSION. */
DN_API dn_status dn_trainer_create(dn_trainer** out, const dn_trainer_params* params);
DN_API void dn_trainer_destroy(dn_trainer* trainer);

/* Train until the run has taken total_env_steps env steps (counted after action repeat; a value at or
 * below the current count returns at once). progress may be NULL. Returns DN_OK, or DN_EABORTED when
 * the callback asked to stop (a checkpoint has been written when the trainer has a run directory). */
DN_API dn_status dn_trainer_run(dn_trainer* trainer, int64_t total_env_steps, dn_progress_fn progress, void* user_data);

/* Play `episodes` test episodes with the run's test policy (config test.policy: DN_ACT_MODE for
 * "sample_mode", DN_ACT_MEAN for "mean"; no exploration noise) and write the returns to
 * returns[0..episodes): the episodes of dn_agent_evaluate with the same seed (the protocol of every
 * evaluation), on the trainer's threads. Errors: DN_EINVAL, DN_EBUFSIZE (n < episodes). */
DN_API dn_status dn_trainer_evaluate(dn_trainer* trainer, int32_t episodes, uint64_t seed, double* returns, size_t n);

/* Write a checkpoint into the run directory now (between episodes). Errors: DN_ESTATE (no run
 * directory), DN_EIO. */
DN_API dn_status dn_trainer_save(dn_trainer* trainer);

/* Env steps taken so far (after action repeat), and whether the trainer resumed a checkpoint. */
DN_API int64_t dn_trainer_env_steps(const dn_trainer* trainer);
DN_API int32_t dn_trainer_resumed(const dn_trainer* trainer);

/* Since 0.8: this process's rank (0 .. processes - 1) and the run's process count (1 without MPI; 0 and 0 for
 * NULL). Rank 0 is the one that writes and reports. */
DN_API int32_t dn_trainer_rank(const dn_trainer* trainer);
DN_API int32_t dn_trainer_processes(const dn_trainer* trainer);

/* Metrics of the last logged step (empty before the first). Borrowed; see dn_metrics. */
DN_API const dn_metrics* dn_trainer_last_metrics(const dn_trainer* trainer);

/* The resolved configuration as TOML text. Size query: with buffer NULL or size too small, *needed (if
 * not NULL) gets the size including the terminating NUL and DN_EBUFSIZE is returned. */
DN_API dn_status dn_trainer_config_toml(const dn_trainer* trainer, char* buffer, size_t size, size_t* needed);

DN_END_DECL

#endif /* DENOISE_TRAINER_H */
