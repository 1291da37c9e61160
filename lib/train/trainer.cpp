#include "train/trainer.h"

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <cstring>
#include <fstream>

#include "analysis/plot.h"
#include "core/error.h"
#include "nn/threads.h"
#include "train/augment.h"
#include "train/checkpoint.h"
#include "train/region_eval.h"
#include "train/run_env.h"

namespace dn::train {
namespace fs = std::filesystem;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

void to_model_batch(const ReplayBatch& replay, int image_size, model::SequenceBatch& out) {
  const int64_t frames = static_cast<int64_t>(replay.chunk) * replay.batch;
  out.time = replay.chunk;
  out.batch = replay.batch;
  out.images.resize(static_cast<size_t>(frames) * 3 * image_size * image_size);
  model::frames_to_model_input(replay.frames.data(), frames, image_size, out.images.data());
  out.actions = replay.actions;
  out.rewards = replay.rewards;
}

uint64_t Trainer::stream_seed(RunStream stream) const {
  const uint64_t seed = derive_seed(settings_.train.seed, static_cast<uint64_t>(stream));
  return comm_->rank() == 0 ? seed : derive_seed(seed, static_cast<uint64_t>(comm_->rank()));  // rank 0: as one process
}

Trainer::Trainer(const Config& config, const std::string& run_dir, int threads, dist::Launch launch)
    : config_(config),
      run_dir_(run_dir),
      threads_(threads),
      replay_(1, 1, 1, 1) {
  config_.resolve_env_defaults();
  config_.validate();
  settings_ = run_settings(config_);
  if (threads < 1) fail(DN_EINVAL, "threads must be >= 1");
  comm_ = dist::connect(launch);
  const dist::RowRange rows = dist::rank_rows(settings_.train.batch_size, comm_->rank(), comm_->size(), "train.batch_size");
  batch_rows_ = static_cast<int>(rows.count);
  nn::set_num_threads(threads);
  // Intermediate gradients are recycled during backward (parameter gradients are bitwise the same):
  // it lowers peak memory by about a quarter (bench train).
  tape_.set_release_grads(true);
  const uint64_t root = settings_.train.seed;
  env_ = make_run_env(settings_, stream_seed(RunStream::CollectEnv), EpisodeUse::Train);
  info_ = env_->info();
  nets_ = std::make_unique<Networks>(config_, info_.action_dim, info_.obs_height, info_.state_dim);
  on_state_ = nets_->acts_on_state();
  on_frames_ = nets_->acts_on_frames();
  if (on_frames_) stack_ = std::make_unique<agent::FrameStack>(info_.obs_height, info_.obs_width, nets_->frames());
  // Without a world model the replay's records are the env's states (float32 bytes), not frames.
  replay_ = on_state_ ? ReplayBuffer(1, info_.state_dim * static_cast<int>(sizeof(float)), 1, info_.action_dim)
                      : ReplayBuffer(info_.obs_height, info_.obs_width, info_.obs_channels, info_.action_dim);
  replay_rng_.reseed(stream_seed(RunStream::Replay));
  explore_rng_.reseed(stream_seed(RunStream::Exploration));
  // The same noise stream on every rank: each keeps its rows of the one-process batch's draws.
  noise_rng_.reseed(derive_seed(root, static_cast<uint64_t>(RunStream::TrainNoise)));
  if (comm_->size() > 1) {
    noise_rng_.set_batch_shard({settings_.train.batch_size, rows.begin, rows.count});
    model_sync_ = std::make_unique<dist::AveragingSync>(comm_);
    policy_sync_ = std::make_unique<dist::AveragingSync>(comm_);
    if (nets_->model) nets_->model->set_gradient_sync(model_sync_.get());
    nets_->policy->set_gradient_sync(policy_sync_.get());
  }
  obs_.resize(on_state_ ? static_cast<size_t>(replay_.frame_bytes()) : env_->observation_size());
  reset_acting();

  if (!run_dir_.empty()) {
    std::error_code ec;
    // Rank r > 0 keeps its replay shard (and its lock) in RUN/replay/rank-R/.
    const fs::path own = fs::path(episode_path(run_dir_, 0, comm_->rank())).parent_path();
    fs::create_directories(own, ec);
    if (ec) fail(DN_EIO, "cannot create run directory " + own.string() + ": " + ec.message());
    lock_ = RunDirLock(comm_->rank() == 0 ? run_dir_ : own.string());
    // Rank 0's `latest` names the checkpoint of every rank (its directory name is its env-step count).
    std::array<int64_t, 1> checkpoint{-1};
    if (comm_->rank() == 0)
      if (const std::string latest = latest_checkpoint(run_dir_); !latest.empty())
        checkpoint[0] = std::stoll(fs::path(latest).filename().string());
    comm_->max(checkpoint);
    if (checkpoint[0] >= 0) {
      const fs::path latest = fs::path(run_dir_) / "ckpt" / std::to_string(checkpoint[0]);
      if (!fs::exists(latest / "state.json", ec))
        fail(DN_EIO, "rank " + std::to_string(comm_->rank()) + " does not see " + latest.string() +
                         ": the run directory must be on a filesystem every process shares");
      load_checkpoint(latest.string());
      resumed_ = true;
    } else if (comm_->rank() == 0) {
      // A run killed before its first checkpoint left lines that no checkpoint accounts for: the fresh
      // start logs them again, so they go (each logged step once).
      trim_metrics(0);
      write_file_atomic((fs::path(run_dir_) / "config.toml").string(), config_.to_toml());
    }
  }
}

Trainer::~Trainer() = default;

void Trainer::reset_acting() {
  if (!nets_->model) {
    acting_.reset(info_.action_dim);
    if (on_frames_) stack_->reset(obs_.data());  // the episode's first frame fills the stack
  } else {
    acting_.reset(*nets_->model);
  }
}

void Trainer::reset_env() {
  if (!on_state_) {
    env_->reset(obs_.data(), obs_.size());
    return;
  }
  env_->reset(nullptr, 0);  // physics only: nothing is rendered
  read_state();
}

envs::StepOutcome Trainer::step_env(const float* action) {
  if (!on_state_) return env_->step(action, static_cast<size_t>(info_.action_dim), obs_.data(), obs_.size());
  const envs::StepOutcome out = env_->step(action, static_cast<size_t>(info_.action_dim), nullptr, 0);
  read_state();
  return out;
}

void Trainer::read_state() {
  std::vector<double> s(static_cast<size_t>(info_.state_dim));
  env_->state(s.data(), s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    const float v = static_cast<float>(s[i]);
    std::memcpy(obs_.data() + i * sizeof(float), &v, sizeof(float));
  }
}

namespace {
// Sums of named metrics over a round's updates (every update reports the same names in the same order).
void accumulate(Metrics& sum, const model::Metrics& add) {
  if (sum.empty()) {
    sum = add;
    return;
  }
  for (size_t i = 0; i < add.size(); ++i) sum[i].second += add[i].second;
}
}  // namespace

void Trainer::train_round(Metrics& metrics) {
  const auto start = std::chrono::steady_clock::now();
  const int64_t iterations = settings_.train.iterations;
  // With N processes each trains on its B / N rows of every batch (the gradients are averaged).
  const int B = batch_rows_, L = settings_.train.chunk_length, augment_shift = settings_.train.augment_shift;
  Metrics model_sum, policy_sum;
  double model_grad_norm_sum = 0;
  for (int64_t it = 0; it < iterations; ++it) {
    auto t = std::chrono::steady_clock::now();
    if (on_frames_) {
      // Transitions of frame stacks for a pixel learner with its own encoder.
      replay_.sample_stacked(B, nets_->frames(), replay_rng_, stacked_, L);
      time_.replay += seconds_since(t);
      t = std::chrono::steady_clock::now();
      const agent::PolicyBatch policy_batch{L, B, nullptr, stacked_.actions.data(), stacked_.rewards.data(), stacked_.pixels.data()};
      accumulate(policy_sum, nets_->policy->update(tape_, policy_batch, noise_rng_));
      time_.policy_update += seconds_since(t);
      ++updates_;
      continue;
    }
    replay_.sample(B, L, replay_rng_, replay_batch_);
    if (on_state_) {
      // No world model: the learner trains on the sampled env states, actions and rewards.
      states_.resize(replay_batch_.frames.size() / sizeof(float));
      std::memcpy(states_.data(), replay_batch_.frames.data(), states_.size() * sizeof(float));
      time_.replay += seconds_since(t);
      t = std::chrono::steady_clock::now();
      const agent::PolicyBatch policy_batch{L, B, states_.data(), replay_batch_.actions.data(), replay_batch_.rewards.data()};
      accumulate(policy_sum, nets_->policy->update(tape_, policy_batch, noise_rng_));
      time_.policy_update += seconds_since(t);
      ++updates_;
      continue;
    }
    random_shift_chunks(replay_batch_, info_.obs_height, info_.obs_width, info_.obs_channels, augment_shift, replay_rng_);
    to_model_batch(replay_batch_, info_.obs_height, batch_);
    time_.replay += seconds_since(t);

    // World-model step (its optimiser steps before the policy's, as the reference code does).
    t = std::chrono::steady_clock::now();
    const model::ModelStep r = nets_->model->step(tape_, batch_, noise_rng_, true);
    time_.model_update += seconds_since(t);

    // Policy step from the batch's posterior signal features (detached copies: the tape is reused).
    t = std::chrono::steady_clock::now();
    const agent::PolicyBatch policy_batch{L, B, r.signal.data(), batch_.actions.data(), batch_.rewards.data()};
    const model::Metrics p = nets_->policy->update(tape_, policy_batch, noise_rng_);
    time_.policy_update += seconds_since(t);
    ++updates_;
    model_grad_norm_sum += r.grad_norm;
    accumulate(model_sum, r.terms);
    accumulate(policy_sum, p);
  }
  const double seconds = seconds_since(start);
  const double n = static_cast<double>(iterations);
  Metrics terms;
  for (const auto& [name, v] : model_sum) terms.push_back({"train/" + name, v / n});
  for (const auto& [name, v] : policy_sum) terms.push_back({"train/" + name, v / n});
  if (nets_->model) terms.push_back({"train/grad_norm/model", model_grad_norm_sum / n});
  average_over_ranks(terms);  // each rank's terms are means over its rows: their mean is the batch's
  metrics.insert(metrics.end(), terms.begin(), terms.end());
  metrics.insert(metrics.end(), {{"train/updates", static_cast<double>(updates_)},
                                 {"train/updates_per_s", n / seconds}});
}

EvalResult Trainer::evaluate(int episodes, uint64_t seed, agent::ActionMode mode,
                             const std::function<void(int, const uint8_t*)>& on_frame) {
  EvalOptions o;
  o.episodes = episodes;
  o.seed = seed;
  o.mode = mode;
  o.threads = threads_;
  o.on_frame = on_frame;
  o.shard = comm_->rank();
  o.shards = comm_->size();
  EvalResult r = run_test_episodes(config_, *nets_, o);
  if (comm_->size() > 1) {
    comm_->sum(r.returns);  // each episode's return from the rank that played it, 0 from the others
    summarize(r);
  }
  return r;
}

void Trainer::average_over_ranks(Metrics& metrics) {
  if (comm_->size() == 1) return;
  std::vector<double> values;
  for (const auto& [name, v] : metrics) values.push_back(v);
  comm_->sum(values);
  for (size_t i = 0; i < values.size(); ++i) metrics[i].second = values[i] / comm_->size();
}

uint64_t Trainer::parameter_hash() const {
  uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a over 64-bit words, then the tail bytes
  for (const auto& [name, tensor] : nets_->parameter_tensors()) {
    const auto* bytes = reinterpret_cast<const uint8_t*>(tensor->data());
    const size_t n = static_cast<size_t>(tensor->numel()) * sizeof(float);
    size_t i = 0;
    for (; i + 8 <= n; i += 8) {
      uint64_t w;
      std::memcpy(&w, bytes + i, 8);
      h = (h ^ w) * 0x100000001b3ull;
    }
    for (; i < n; ++i) h = (h ^ bytes[i]) * 0x100000001b3ull;
  }
  return h;
}

void Trainer::check_parameters_agree() {
  if (comm_->size() == 1) return;
  const uint64_t mine = parameter_hash();
  const std::vector<uint8_t> all = comm_->all_gather(&mine, sizeof(mine));
  uint64_t first;
  std::memcpy(&first, all.data(), sizeof(first));
  for (int r = 1; r < comm_->size(); ++r) {
    uint64_t theirs;
    std::memcpy(&theirs, all.data() + static_cast<size_t>(r) * sizeof(theirs), sizeof(theirs));
    if (theirs != first)
      fail(DN_ESTATE, "the parameters of rank " + std::to_string(r) + " differ from rank 0's after " + std::to_string(updates_) +
                          " updates (every rank must run the same build with the same threads per rank): the run stops");
  }
}

void Trainer::test_round(Metrics& metrics) {
  const auto start = std::chrono::steady_clock::now();
  check_parameters_agree();
  const EvalResult r = evaluate(settings_.test.episodes, derive_seed(settings_.test.seed, static_cast<uint64_t>(test_rounds_)),
                                test_mode());
  ++test_rounds_;
  double lo = r.returns.front(), hi = r.returns.front();
  for (double x : r.returns) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  metrics.insert(metrics.end(), {{"eval/return_mean", r.mean}, {"eval/return_std", r.stddev}, {"eval/return_min", lo},
                                 {"eval/return_max", hi}, {"eval/episodes", static_cast<double>(r.returns.size())}});
  if (nets_->model && has_region_eval(settings_) && comm_->rank() == 0) {  // rank 0 alone logs
    // The same 100 random-action frames every round (made once from the test seed): does the model
    // reconstruct the agent, and does x hold it (the signal decode)?
    const uint64_t seed = region_eval_seed(settings_);
    if (!region_set_) region_set_ = std::make_unique<RegionSet>(collect_region_set(settings_, seed, std::min<int64_t>(100, info_.max_episode_steps)));
    const analysis::RegionErrors e = region_errors(*nets_->model, *region_set_, seed);
    metrics.insert(metrics.end(), {{"eval/region_mse/foreground", e.foreground}, {"eval/region_mse/background", e.background}});
    if (e.signal_foreground) metrics.push_back({"eval/region_mse/signal_foreground", *e.signal_foreground});
    if (e.noise_background) metrics.push_back({"eval/region_mse/noise_background", *e.noise_background});
  }
  if (comm_->rank() == 0) analysis::write_run_plot(run_dir_, static_cast<double>(env_steps_), metrics);  // never throws
  time_.test += seconds_since(start);
}

void Trainer::agent_step() {
  const auto start = std::chrono::steady_clock::now();
  std::vector<float> action(static_cast<size_t>(info_.action_dim));
  if (env_steps_ < settings_.train.prefill_steps) {
    for (auto& a : action) a = static_cast<float>(explore_rng_.uniform(-1, 1));
  } else if (on_state_) {
    std::vector<float> state(static_cast<size_t>(info_.state_dim));
    std::memcpy(state.data(), obs_.data(), obs_.size());
    agent::act_on_state(*nets_->policy, acting_, state.data(), info_.state_dim, agent::ActionMode::Explore,
                        settings_.train.exploration_noise, tape_, explore_rng_, action.data());
  } else if (on_frames_) {
    const auto& stack = stack_->observation();
    stack_values_.assign(stack.begin(), stack.end());
    agent::act_on_state(*nets_->policy, acting_, stack_values_.data(), static_cast<int64_t>(stack_values_.size()),
                        agent::ActionMode::Explore, settings_.train.exploration_noise, tape_, explore_rng_, action.data());
  } else {
    agent::act(*nets_->model, *nets_->policy, acting_, obs_.data(), agent::ActionMode::Explore,
               settings_.train.exploration_noise, tape_, explore_rng_, action.data());
  }
  const auto acted = std::chrono::steady_clock::now();
  time_.act += std::chrono::duration<double>(acted - start).count();
  const envs::StepOutcome out = step_env(action.data());
  if (on_frames_) stack_->push(obs_.data());
  const auto stepped = std::chrono::steady_clock::now();
  time_.env += std::chrono::duration<double>(stepped - acted).count();
  replay_.add_step(action.data(), static_cast<float>(out.reward), obs_.data());
  // Env steps count after the action repeat, as the paper does, over all ranks (they step in lockstep).
  env_steps_ += static_cast<int64_t>(out.control_steps) * comm_->size();
  episode_return_ += out.reward;
  if (out.truncated || out.terminated) {
    replay_.end_episode();
    if (!run_dir_.empty())
      save_episode(episode_path(run_dir_, episodes_, comm_->rank()), replay_.episodes().back(), info_, on_state_);
    ++episodes_;
  }
  time_.replay += seconds_since(stepped);
  collect_seconds_ += seconds_since(start);
}

namespace {
// A run call's closing time-split record (finish_run): not a training line.
bool is_time_split(const std::string& line) { return line.find("\"time/wall_s\"") != std::string::npos; }
}  // namespace

void Trainer::log(const Metrics& metrics) {
  last_metrics_ = metrics;
  const std::string line = metrics_to_json(metrics);
  if (run_dir_.empty()) return;
  if (comm_->rank() != 0) {  // rank 0 writes the run's metrics; every rank counts them (checkpoints)
    if (!is_time_split(line)) ++metrics_lines_;
    return;
  }
  std::ofstream out(fs::path(run_dir_) / "metrics.jsonl", std::ios::app);
  out << line << "\n";
  if (!out) fail(DN_EIO, "cannot append to " + (fs::path(run_dir_) / "metrics.jsonl").string());
  if (!is_time_split(line)) ++metrics_lines_;
}

void Trainer::trim_metrics(int64_t keep_lines) {
  const std::string path = (fs::path(run_dir_) / "metrics.jsonl").string();
  std::ifstream in(path);
  if (!in) return;
  std::string kept, line;
  int64_t training = 0;
  bool dropped = false;
  while (std::getline(in, line)) {
    if (is_time_split(line) || training < keep_lines) {
      if (!is_time_split(line)) ++training;
      kept += line + "\n";
    } else {
      dropped = true;
    }
  }
  if (dropped) write_file_atomic(path, kept);
}

bool Trainer::run(int64_t total_env_steps, const ProgressFn& progress, const std::atomic<bool>* stop) {
  const int64_t prefill = settings_.train.prefill_steps, train_interval = settings_.train.interval;
  const int64_t test_interval = settings_.test.interval, checkpoint_interval = settings_.checkpoint_interval;
  const int chunk = settings_.train.chunk_length;
  const auto start = std::chrono::steady_clock::now();
  time_ = {};
  for (auto* sync : {model_sync_.get(), policy_sync_.get()})
    if (sync) sync->reset_counters();
  bool stopping = false;
  while (env_steps_ < total_env_steps || env_->episode_running()) {
    if (!env_->episode_running()) {
      // Episode boundary: the only place where the run stops and checkpoints, so a resumed run
      // continues exactly where this one left off.
      // Every rank stops where any asks to: the ranks agree at every episode boundary.
      std::array<int64_t, 1> stop_here{stopping || (stop && stop->load()) ? 1 : 0};
      comm_->max(stop_here);
      if (stop_here[0]) {
        if (!run_dir_.empty()) save_checkpoint();
        return finish_run(false, seconds_since(start), progress);
      }
      if (!run_dir_.empty() && env_steps_ - last_checkpoint_ >= checkpoint_interval) save_checkpoint();
      if (env_steps_ >= total_env_steps) break;
      reset_env();
      replay_.begin_episode(obs_.data());
      reset_acting();
      episode_return_ = 0;
    }
    Metrics metrics;
    if (env_steps_ >= prefill) {
      if ((last_train_ < 0 || env_steps_ - last_train_ >= train_interval) && replay_.can_sample(chunk)) {
        train_round(metrics);
        last_train_ = env_steps_;
      }
      if (last_test_ < 0 || env_steps_ - last_test_ >= test_interval) {
        test_round(metrics);
        last_test_ = env_steps_;
      }
    }
    if (!metrics.empty()) {
      metrics.insert(metrics.begin(), {"env_steps", static_cast<double>(env_steps_)});
      log(metrics);
      if (progress && comm_->rank() == 0 && !progress(metrics)) stopping = true;
    }
    agent_step();
    if (!env_->episode_running()) {
      // The ranks end their episodes together: the mean return of their N episodes.
      Metrics returns{{"episode/return", episode_return_}};
      average_over_ranks(returns);
      Metrics episode{{"env_steps", static_cast<double>(env_steps_)},
                      {"episode/return", returns[0].second},
                      {"episode/length", static_cast<double>(info_.max_episode_steps)},
                      {"episode/count", static_cast<double>(episodes_ * comm_->size())},
                      {"fps/collect", static_cast<double>(env_steps_) / std::max(collect_seconds_, 1e-9)}};
      log(episode);
      if (progress && comm_->rank() == 0 && !progress(episode)) stopping = true;
    }
    if (stop && stop->load()) stopping = true;
  }
  if (!run_dir_.empty() && last_checkpoint_ != env_steps_) save_checkpoint();
  return finish_run(!stopping, seconds_since(start), progress);
}

bool Trainer::finish_run(bool finished, double wall, const ProgressFn& progress) {
  const std::pair<const char*, double> parts[] = {{"env", time_.env},
                                                  {"act", time_.act},
                                                  {"replay", time_.replay},
                                                  {"model_update", time_.model_update},
                                                  {"policy_update", time_.policy_update},
                                                  {"test", time_.test},
                                                  {"checkpoint", time_.checkpoint}};
  double accounted = 0;
  for (const auto& [name, s] : parts) accounted += s;
  Metrics m{{"env_steps", static_cast<double>(env_steps_)}, {"time/wall_s", wall}};
  for (const auto& [name, s] : parts) m.push_back({std::string("time/") + name + "_s", s});
  m.push_back({"time/other_s", std::max(0.0, wall - accounted)});
  const double denom = std::max(wall, 1e-9);
  for (const auto& [name, s] : parts) m.push_back({std::string("time/frac/") + name, s / denom});
  m.push_back({"time/frac/other", std::max(0.0, wall - accounted) / denom});
  if (model_sync_) {
    // Parts of model_update and policy_update: the gradient exchanges (packing and MPI_Allreduce) of
    // this run call, and their bytes per process.
    m.push_back({"time/allreduce/model_s", model_sync_->seconds()});
    m.push_back({"time/allreduce/policy_s", policy_sync_->seconds()});
    m.push_back({"dist/allreduce_bytes/model", static_cast<double>(model_sync_->bytes())});
    m.push_back({"dist/allreduce_bytes/policy", static_cast<double>(policy_sync_->bytes())});
    m.push_back({"dist/allreduce_calls/model", static_cast<double>(model_sync_->calls())});
    m.push_back({"dist/allreduce_calls/policy", static_cast<double>(policy_sync_->calls())});
    m.push_back({"dist/processes", static_cast<double>(comm_->size())});
  }
  log(m);
  if (progress && comm_->rank() == 0) progress(m);  // the run is over: its answer no longer matters
  return finished;
}

void Trainer::save_checkpoint() {
  if (run_dir_.empty()) fail(DN_ESTATE, "this trainer has no run directory");
  if (env_->episode_running()) fail(DN_ESTATE, "checkpoints are written between episodes");
  const auto start = std::chrono::steady_clock::now();
  CheckpointState s;
  s.env_steps = env_steps_;
  s.updates = updates_;
  s.episodes = episodes_;
  s.test_rounds = test_rounds_;
  s.last_train = last_train_;
  s.last_test = last_test_;
  replay_rng_.save(s.rng_words);
  explore_rng_.save(s.rng_words);
  noise_rng_.save(s.rng_words);
  s.env_random_state = env_->save_random_state();
  s.metrics_lines = metrics_lines_;
  s.processes = comm_->size();
  if (comm_->size() > 1) {
    // Rank 0 writes the one checkpoint, with every rank's streams and collection env (their words).
    std::vector<uint64_t> words{s.rng_words.size()};
    words.insert(words.end(), s.rng_words.begin(), s.rng_words.end());
    words.insert(words.end(), s.env_random_state.begin(), s.env_random_state.end());
    std::vector<uint8_t> bytes(words.size() * sizeof(uint64_t));
    std::memcpy(bytes.data(), words.data(), bytes.size());
    const auto all = comm_->gather(bytes);
    for (size_t r = 1; r < all.size(); ++r) {
      std::vector<uint64_t> w(all[r].size() / sizeof(uint64_t));
      std::memcpy(w.data(), all[r].data(), w.size() * sizeof(uint64_t));
      const auto rng_end = w.begin() + 1 + static_cast<std::ptrdiff_t>(w[0]);
      s.ranks.push_back({std::vector<uint64_t>(w.begin() + 1, rng_end), std::vector<uint64_t>(rng_end, w.end())});
    }
  }
  if (comm_->rank() == 0) write_checkpoint(run_dir_, *nets_, config_, s);
  last_checkpoint_ = env_steps_;
  time_.checkpoint += seconds_since(start);
}

void Trainer::load_checkpoint(const std::string& dir) {
  const Config saved = read_checkpoint_config(dir);
  const auto diffs = saved.differences(config_);
  if (!diffs.empty()) {
    std::string list;
    for (const auto& d : diffs) list += "\n  " + d;
    fail(DN_EINVAL, "the checkpoint in " + dir + " was made with a different config (checkpoint vs now):" + list +
                        "\nuse the same settings to resume, or another run directory");
  }
  CheckpointState s = read_checkpoint(dir, *nets_);
  if (s.processes != comm_->size())
    fail(DN_EINVAL, "the checkpoint in " + dir + " was made by " + std::to_string(s.processes) + " process" +
                        (s.processes == 1 ? "" : "es") + ", this run has " + std::to_string(comm_->size()) +
                        ": resume it with the same count (mpirun -np " + std::to_string(s.processes) + "), or use another run directory");
  if (comm_->rank() > 0) {
    const RankState& own = s.ranks[static_cast<size_t>(comm_->rank() - 1)];
    s.rng_words = own.rng_words;
    s.env_random_state = own.env_random_state;
  }
  env_steps_ = s.env_steps;
  updates_ = s.updates;
  episodes_ = s.episodes;
  test_rounds_ = s.test_rounds;
  last_train_ = s.last_train;
  last_test_ = s.last_test;
  last_checkpoint_ = s.env_steps;
  if (s.metrics_lines >= 0) {
    if (comm_->rank() == 0) trim_metrics(s.metrics_lines);
    metrics_lines_ = s.metrics_lines;
  }
  if (s.rng_words.size() != 3 * Rng::kSavedWords) fail(DN_EFORMAT, "checkpoint " + dir + ": bad RNG state");
  const uint64_t* in = s.rng_words.data();
  replay_rng_.load(in);
  explore_rng_.load(in);
  noise_rng_.load(in);
  env_->load_random_state(s.env_random_state);
  std::vector<ReplayBuffer::Episode> episodes;
  for (int64_t e = 0; e < episodes_; ++e)
    episodes.push_back(load_episode(episode_path(run_dir_, e, comm_->rank()), info_, on_state_));
  replay_.restore(std::move(episodes));
}

}  // namespace dn::train
