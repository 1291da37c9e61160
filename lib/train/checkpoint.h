// Run-directory files: checkpoints (safetensors weights and optimiser moments, state.json with counters
// and RNG states, the resolved config), replay episodes, metrics lines. Everything is written
// atomically: a temporary name, fsync, rename, then the `latest` pointer (architecture.md, "Files").
//
//   RUN/config.toml          resolved configuration
//   RUN/metrics.jsonl        one JSON object per log step
//   RUN/replay/episode-NNNNNN.safetensors   one per complete episode (frames U8, actions, rewards F32);
//                            a run on N processes keeps rank 0's there and rank r's in RUN/replay/rank-R/
//   RUN/ckpt/latest          name of the newest complete checkpoint directory
//   RUN/ckpt/<env_steps>/    model.safetensors, optim.safetensors, state.json, config.toml
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "envs/environment.h"
#include "train/config.h"
#include "train/replay.h"

namespace dn::train {

class Networks;
using Metrics = std::vector<std::pair<std::string, double>>;

// What a process of a multi-process run keeps of its own: its streams and its collection env.
struct RankState {
  std::vector<uint64_t> rng_words, env_random_state;
};

struct CheckpointState {
  int64_t env_steps = 0, updates = 0, episodes = 0, test_rounds = 0, last_train = -1, last_test = -1;
  std::vector<uint64_t> rng_words;         // the trainer's streams, in a fixed order
  std::vector<uint64_t> env_random_state;  // the collection env between episodes
  // Lines of RUN/metrics.jsonl logged by training so far (the time-split records of run calls not
  // counted): a resumed run drops the later ones, which it logs again. -1: not recorded (before 0.7).
  int64_t metrics_lines = -1;
  // Processes of the run (1 without MPI; absent before 0.8: 1). rng_words and env_random_state are rank
  // 0's; ranks[r - 1] holds rank r's. `episodes` counts each rank's own (every rank has as many).
  int64_t processes = 1;
  std::vector<RankState> ranks;
};

// Write `content` to `path` through a temporary file, fsync and rename. Throws DN_EIO.
// An exclusive lock on RUN/lock for the lifetime of the object (flock: released when the process dies),
// so two trainers never write into one run directory. Throws DN_ESTATE if another process holds it.
class RunDirLock {
 public:
  RunDirLock() = default;
  explicit RunDirLock(const std::string& run_dir);
  RunDirLock(RunDirLock&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  RunDirLock& operator=(RunDirLock&& o) noexcept;
  ~RunDirLock();

 private:
  int fd_ = -1;
};

void write_file_atomic(const std::string& path, const std::string& content);

// The newest complete checkpoint directory of a run ("" if none). Throws DN_EFORMAT if `latest`
// names a missing directory.
std::string latest_checkpoint(const std::string& run_dir);
void write_checkpoint(const std::string& run_dir, const Networks& nets, const Config& config, const CheckpointState& state);
// The config a checkpoint was made with (its config.toml merged over the paper preset, per-env values
// of keys newer than the run resolved).
Config read_checkpoint_config(const std::string& checkpoint_dir);
// The counters and RNG states of a checkpoint's state.json, checked (DN_EFORMAT names what is wrong).
CheckpointState read_checkpoint_state(const std::string& checkpoint_dir);
// Load weights and optimiser states into nets (after checking every tensor), and return the state.
CheckpointState read_checkpoint(const std::string& checkpoint_dir, Networks& nets);
// Weights only, and the env-step count, for agents.
void read_checkpoint_weights(const std::string& checkpoint_dir, Networks& nets);
int64_t read_checkpoint_env_steps(const std::string& checkpoint_dir);
// A run directory or a checkpoint directory, resolved to a checkpoint directory. Throws DN_ENOTFOUND.
std::string resolve_checkpoint(const std::string& run_or_checkpoint);

// RUN/replay/episode-NNNNNN.safetensors of rank 0 (every run's), RUN/replay/rank-R/... of rank R > 0.
std::string episode_path(const std::string& run_dir, int64_t index, int rank = 0);
// An episode file: frames (U8 [n, H, W, C]), or with `states` the env's states (F32 [n, state_dim], the
// replay's records of a model.kind = state run, float32 bytes), actions and rewards.
void save_episode(const std::string& path, const ReplayBuffer::Episode& episode, const envs::EnvInfo& info,
                  bool states = false);
ReplayBuffer::Episode load_episode(const std::string& path, const envs::EnvInfo& info, bool states = false);

// {"env_steps": 1000, "train/loss/obs": ...} on one line.
std::string metrics_to_json(const Metrics& metrics);

}  // namespace dn::train
