#include "train/episode_runner.h"

#include <atomic>
#include <cmath>
#include <exception>
#include <mutex>
#include <thread>

#include "core/error.h"
#include "agent/frame_stack.h"
#include "nn/threads.h"
#include "train/run_env.h"
#include "train/run_streams.h"

namespace dn::train {

namespace {

uint64_t episode_stream(uint64_t seed, RunStream stream, int episode) {
  return derive_seed(derive_seed(seed, static_cast<uint64_t>(stream)), static_cast<uint64_t>(episode));
}

// model.kind = state: physics-only steps, the policy acting on the env's true state.
double play_state_episode(const Config& config, const Networks& nets, const EvalOptions& o, int e) {
  auto env = make_run_env(run_settings(config), derive_seed(o.seed, static_cast<uint64_t>(e)));
  const envs::EnvInfo info = env->info();
  std::vector<double> s(static_cast<size_t>(info.state_dim));
  std::vector<float> state(s.size()), action(static_cast<size_t>(info.action_dim));
  auto read_state = [&] {
    env->state(s.data(), s.size());
    for (size_t i = 0; i < s.size(); ++i) state[i] = static_cast<float>(s[i]);
  };
  agent::ActingState acting;
  acting.reset(info.action_dim);
  Rng rng(episode_stream(o.seed, RunStream::Eval, e));
  nn::Tape tape;
  env->reset(nullptr, 0);
  read_state();
  double total = 0;
  envs::StepOutcome out;
  do {
    agent::act_on_state(*nets.policy, acting, state.data(), info.state_dim, o.mode, 0.0, tape, rng, action.data());
    out = env->step(action.data(), action.size(), nullptr, 0);
    read_state();
    total += out.reward;
  } while (!out.truncated && !out.terminated);
  return total;
}

double play_agent_episode(const Config& config, const Networks& nets, const EvalOptions& o, int e) {
  if (nets.acts_on_state()) return play_state_episode(config, nets, o, e);
  auto env = make_run_env(run_settings(config), derive_seed(o.seed, static_cast<uint64_t>(e)));
  std::vector<uint8_t> obs(env->observation_size());
  std::vector<float> action(static_cast<size_t>(env->info().action_dim));
  agent::ActingState state;
  if (nets.model)
    state.reset(*nets.model);
  else
    state.reset(env->info().action_dim);
  Rng rng(episode_stream(o.seed, RunStream::Eval, e));
  nn::Tape tape;
  env->reset(obs.data(), obs.size());
  if (o.on_frame) o.on_frame(e, obs.data());
  // A pixel learner without a world model acts on the stack of the last frames (the first repeated).
  std::unique_ptr<agent::FrameStack> stack;
  std::vector<float> stacked;
  if (nets.acts_on_frames()) {
    stack = std::make_unique<agent::FrameStack>(env->info().obs_height, env->info().obs_width, nets.frames());
    stack->reset(obs.data());
  }
  double total = 0;
  envs::StepOutcome out;
  do {
    if (stack) {
      stacked.assign(stack->observation().begin(), stack->observation().end());
      agent::act_on_state(*nets.policy, state, stacked.data(), static_cast<int64_t>(stacked.size()), o.mode, 0.0, tape, rng,
                          action.data());
    } else {
      agent::act(*nets.model, *nets.policy, state, obs.data(), o.mode, 0.0, tape, rng, action.data());
    }
    out = env->step(action.data(), action.size(), obs.data(), obs.size());
    if (stack) stack->push(obs.data());
    total += out.reward;
    if (o.on_frame) o.on_frame(e, obs.data());
  } while (!out.truncated && !out.terminated);
  return total;
}

double play_random_episode(const Config& config, const EvalOptions& o, int e) {
  auto env = make_run_env(run_settings(config), derive_seed(o.seed, static_cast<uint64_t>(e)));
  std::vector<float> action(static_cast<size_t>(env->info().action_dim));
  Rng rng(episode_stream(o.seed, RunStream::RandomBaseline, e));
  // The random policy sees nothing: physics-only steps give the same rewards as rendered ones.
  env->reset(nullptr, 0);
  double total = 0;
  envs::StepOutcome out;
  do {
    for (float& a : action) a = static_cast<float>(rng.uniform(-1.0, 1.0));
    out = env->step(action.data(), action.size(), nullptr, 0);
    total += out.reward;
  } while (!out.truncated && !out.terminated);
  return total;
}

void mean_and_stddev(const std::vector<double>& v, double& mean, double& stddev) {
  double sum = 0, sq = 0;
  for (double r : v) sum += r;
  mean = sum / static_cast<double>(v.size());
  for (double r : v) sq += (r - mean) * (r - mean);
  stddev = std::sqrt(sq / static_cast<double>(v.size()));
}

}  // namespace

EvalResult run_test_episodes(const Config& config, const Networks& nets, const EvalOptions& o) {
  if (o.episodes < 1) fail(DN_EINVAL, "evaluate: episodes must be >= 1");
  if (o.threads < 1) fail(DN_EINVAL, "evaluate: threads must be >= 1");
  EvalResult r;
  r.returns.resize(static_cast<size_t>(o.episodes));
  if (o.random_baseline) r.random_returns.resize(static_cast<size_t>(o.episodes));
  if (o.shards < 1 || o.shard < 0 || o.shard >= o.shards) fail(DN_EINVAL, "evaluate: bad episode shard");
  // This process's episodes: shard, shard + shards, ... (all of them without shards).
  const int mine = (o.episodes - o.shard + o.shards - 1) / o.shards;
  std::atomic<int> next{0};
  std::mutex mutex;
  std::exception_ptr failure;
  auto worker = [&] {
    const int saved = nn::num_threads();
    nn::set_num_threads(1);  // acting is one frame at a time; results then do not depend on the worker count
    for (int k = next++; k < mine; k = next++) {
      const int e = o.shard + k * o.shards;
      try {
        r.returns[static_cast<size_t>(e)] = play_agent_episode(config, nets, o, e);
        if (o.random_baseline) r.random_returns[static_cast<size_t>(e)] = play_random_episode(config, o, e);
      } catch (...) {
        const std::lock_guard lock(mutex);
        if (!failure) failure = std::current_exception();
        next = mine;  // the others stop after their current episode
      }
    }
    nn::set_num_threads(saved);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < std::min(o.threads, mine); ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  summarize(r);
  return r;
}

void summarize(EvalResult& r) {
  mean_and_stddev(r.returns, r.mean, r.stddev);
  if (!r.random_returns.empty()) mean_and_stddev(r.random_returns, r.random_mean, r.random_stddev);
}

}  // namespace dn::train
