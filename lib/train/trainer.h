// The online training loop of Denoised MDP (algorithm.md §3, the paper's Algorithm 1): collect with the
// current policy, train the world model and the policy on replayed chunks every train.interval env
// steps, test every test.interval, checkpoint every checkpoint.interval. Env steps are counted after
// action repeat, as the paper does.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "agent/acting.h"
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
  Trainer(const Config& config, const std::string& run_dir, int threads);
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
  // Logs (and passes to `progress`) the time split of this run call; returns `finished`.
  bool finish_run(bool finished, double wall_seconds, const ProgressFn& progress);

  Config config_;
  RunSettings settings_;  // config_'s run-level sections, typed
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
