// The one test-episode protocol (architecture.md, "Learner components"): the trainer's test rounds,
// dn_trainer_evaluate, dn_agent_evaluate and `denoise eval` all play their episodes here, so one seed
// means one set of episodes everywhere. Episode e of seed S runs in a fresh env seeded derive_seed(S, e)
// (the env's whole time limit, the run's action repeat), with a fresh acting state whose stream is
// derive_seed(derive_seed(S, Eval), e); the random-policy baseline plays the same env seeds with uniform
// actions in [-1, 1] from derive_seed(derive_seed(S, RandomBaseline), e). Episodes are independent, so
// they run on `threads` workers (one GEMM thread each) and give the same returns for any count.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "agent/acting.h"
#include "train/config.h"
#include "train/networks.h"

namespace dn::train {

struct EvalResult {
  std::vector<double> returns, random_returns;  // random_returns empty without the baseline
  double mean = 0, stddev = 0, random_mean = 0, random_stddev = 0;
};

struct EvalOptions {
  int episodes = 10;
  uint64_t seed = 1;
  agent::ActionMode mode = agent::ActionMode::Mode;
  int threads = 1;
  bool random_baseline = false;
  // Every frame of the agent's episodes (uint8 HWC, the reset frame first), from the worker playing
  // the episode: calls for different episodes may run concurrently, those of one episode in order.
  // Never called for an agent that acts on the env's state (its episodes render nothing).
  std::function<void(int episode, const uint8_t* frame)> on_frame;
  // A multi-process evaluation: this process plays episodes e with e % shards == shard only; the others'
  // returns are 0 here (the trainer sums the processes' results, then summarize()).
  int shard = 0, shards = 1;
};

// mean and stddev (population, as numpy's std) of the returns and random returns.
void summarize(EvalResult& result);

// Play options.episodes test episodes of `config`'s env (env.id, env.action_repeat) with the networks,
// which are only read. Throws DN_EINVAL for episodes or threads < 1; rethrows a worker's error.
EvalResult run_test_episodes(const Config& config, const Networks& nets, const EvalOptions& options);

}  // namespace dn::train
