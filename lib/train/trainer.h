// The online training loop of Denoised MDP (algorithm.md §3, the paper's Algorithm 1): collect with the
// current policy, train the world model and the policy on replayed chunks every train.interval env
// steps, test every test.interval, checkpoint every checkpoint.interval. Env steps are counted after
// action repeat, as the paper does.
//
// Data-parallel (lib/dist; launch mpi, or auto under mpirun/srun): N processes train one run. Each
// steps its own collection env (streams derived from the run seed and its rank), keeps its own replay
// shard (RUN/replay/rank-R/, rank 0's in RUN/replay/) and trains on train.batch_size / N of every batch;
// gradients are averaged before every clip, and the training noise is the one-process batch's, sliced
// by rank (Rng::BatchShard), so parameters stay the same bits on every rank (a hash is compared every test
// round). Env steps count globally (every agent step of the N processes adds N x its env steps), so
// every interval means what it means in one process. Rank 0 writes config, metrics, plots and the
// checkpoints (holding every rank's streams); test episodes are spread over the ranks. Every call below is
// collective: all ranks make it; progress is called on rank 0 only. Episodes must have the same length on
// every rank (the envs' episodes end only at their time limit).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "agent/acting.h"
#include "agent/frame_stack.h"
#include "dist/communicator.h"
#include "envs/environment.h"
#include "model/family.h"
#include "train/checkpoint.h"
#include "train/config.h"
#include "train/episode_runner.h"
#include "train/networks.h"
#include "train/replay.h"
#include "train/run_streams.h"

namespace dn::train {

using Metrics = std::vector<std::pair<std::string, double>>;

// Return false to stop the run (it then ends at the next episode boundary with a checkpoint).
using ProgressFn = std::function<bool(const Metrics& metrics)>;


// A sampled replay batch as world-model input (uint8 HWC frames to float CHW in [-0.5, 0.5]).
void to_model_batch(const ReplayBatch& replay, int image_size, model::SequenceBatch& out);

struct RegionSet;

// Where the wall time of one Trainer::run call went, in seconds. At the end of every run call the trainer
// logs these (time/<part>_s), their fractions of time/wall_s (time/frac/<part>) and the rest (other).
struct TimeSplit {
  double env = 0;            // env.step: physics, rendering and distractors of training episodes
  double act = 0;            // choosing training actions (encoder + filter + actor)
  double replay = 0;         // storing steps and episodes, sampling and converting batches
  double model_update = 0;   // world-model forward, backward and Adam
  double policy_update = 0;  // the policy learner's updates
  double test = 0;           // test episodes, region errors and the run's plot
  double checkpoint = 0;     // writing checkpoints
};

class Trainer {
 public:
  // run_dir may be empty (nothing is written). An existing run directory with a checkpoint is resumed;
  // a checkpoint whose config differs is refused with DN_EINVAL naming the keys.
  Trainer(const Config& config, const std::string& run_dir, int threads, dist::Launch launch = dist::Launch::none);
  ~Trainer();

  // Train until total_env_steps (the run's total: a larger value continues a finished run).
  // Returns false if stopped early (progress returned false, or *stop became true).
  bool run(int64_t total_env_steps, const ProgressFn& progress, const std::atomic<bool>* stop = nullptr);
  // Test episodes with the given action mode (train/episode_runner.h: the protocol of every evaluation),
  // on the trainer's thread count; optionally hand every frame (uint8 HWC) to on_frame (from the workers).
  EvalResult evaluate(int episodes, uint64_t seed, agent::ActionMode mode,
                      const std::function<void(int episode, const uint8_t* frame)>& on_frame = {});
  // The action mode of test episodes (config key test.policy).
  agent::ActionMode test_mode() const { return agent::test_action_mode(settings_.test.policy); }
  // Write a checkpoint now (only between episodes; the run loop does it at episode boundaries).
  void save_checkpoint();

  int64_t env_steps() const { return env_steps_; }
  int64_t updates() const { return updates_; }
  const Metrics& last_metrics() const { return last_metrics_; }
  const Config& config() const { return config_; }
  const Networks& networks() const { return *nets_; }
  bool resumed() const { return resumed_; }
  int rank() const { return comm_->rank(); }
  int processes() const { return comm_->size(); }
  // A hash of every parameter's bytes (the world model's and the learner's).
  uint64_t parameter_hash() const;

 private:
  void train_round(Metrics& metrics);
  // The collection env, pixels or (model.kind = state) physics only with obs_ holding the state.
  void reset_env();
  envs::StepOutcome step_env(const float* action);
  void read_state();
  void reset_acting();
  void test_round(Metrics& metrics);
  void agent_step();
  void log(const Metrics& metrics);
  // On resume: RUN/metrics.jsonl without the training lines logged after the checkpoint (a killed run's),
  // which the resumed run logs again; the time-split records of earlier run calls stay.
  void trim_metrics(int64_t keep_lines);
  void load_checkpoint(const std::string& dir);
  // Every rank's parameters equal rank 0's, or DN_ESTATE naming the first rank that differs.
  void check_parameters_agree();
  // The mean of named values over the ranks (every rank has the same names in the same order).
  void average_over_ranks(Metrics& metrics);
  uint64_t stream_seed(RunStream stream) const;  // the rank's seed of a per-rank stream
  // Logs (and passes to `progress`) the time split of this run call; returns `finished`.
  bool finish_run(bool finished, double wall_seconds, const ProgressFn& progress);

  Config config_;
  RunSettings settings_;  // config_'s run-level sections, typed
  std::shared_ptr<dist::Communicator> comm_;
  std::unique_ptr<dist::AveragingSync> model_sync_, policy_sync_;  // with more than one process
  int batch_rows_ = 0;  // this rank's rows of every training batch
  std::string run_dir_;
  RunDirLock lock_;  // held while the trainer lives
  int threads_;
  std::unique_ptr<envs::Environment> env_;
  envs::EnvInfo info_{};
  std::unique_ptr<Networks> nets_;
  ReplayBuffer replay_;
  Rng replay_rng_, explore_rng_, noise_rng_;
  nn::Tape tape_;
  agent::ActingState acting_;
  bool on_state_ = false;     // model.kind = state: no world model, no rendering
  bool on_frames_ = false;    // model.kind = curl: no world model, the policy acts on frame stacks
  std::unique_ptr<agent::FrameStack> stack_;  // on_frames_: the current episode's last frames
  std::vector<float> stack_values_;           // its stack as the learner's input (0..255)
  StackedBatch stacked_;                      // on_frames_: a sampled batch
  std::vector<uint8_t> obs_;  // the current frame, or the current state as float32 bytes
  std::vector<float> states_;  // a sampled batch's states (on_state_)
  model::SequenceBatch batch_;
  ReplayBatch replay_batch_;
  int64_t env_steps_ = 0, updates_ = 0, episodes_ = 0, test_rounds_ = 0;
  int64_t metrics_lines_ = 0;  // training lines in RUN/metrics.jsonl (CheckpointState::metrics_lines)
  int64_t last_train_ = -1, last_test_ = -1, last_checkpoint_ = 0;
  double episode_return_ = 0;
  Metrics last_metrics_;
  std::unique_ptr<RegionSet> region_set_;  // video-background envs: frames for the per-region error
  bool resumed_ = false;
  double collect_seconds_ = 0;
  TimeSplit time_;  // of the current run call
};

}  // namespace dn::train
