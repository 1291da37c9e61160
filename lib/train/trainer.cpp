#include "train/trainer.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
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

// Tensors of a module's parameters under "prefix.name".
void add_named(nn::TensorRefs& out, const std::string& prefix, const std::vector<nn::Parameter*>& params) {
  for (const nn::Parameter* p : params) out.emplace_back(prefix + p->name, &p->value);
}

// The part of a checkpoint under `prefix.`, with the prefix removed.
nn::SafetensorsContent under(const nn::SafetensorsContent& content, const std::string& prefix) {
  nn::SafetensorsContent sub;
  for (const auto& [name, t] : content.tensors)
    if (name.rfind(prefix, 0) == 0) sub.tensors.emplace(name.substr(prefix.size()), t);
  for (const auto& [key, value] : content.metadata)
    if (key.rfind(prefix, 0) == 0) sub.metadata.emplace(key.substr(prefix.size()), value);
  return sub;
}

}  // namespace

model::WorldModelConfig Networks::model_config(const Config& c, int64_t action_dim, int image_size) {
  c.require_resolved();
  model::WorldModelConfig m;
  m.sizes = {c.get_int("model.x.belief_size"), c.get_int("model.x.state_size"), c.get_int("model.y.belief_size"),
             c.get_int("model.y.state_size"),  c.get_int("model.z.belief_size"), c.get_int("model.z.state_size"),
             c.get_bool("model.z.prior_uses_y")};
  m.action_dim = action_dim;
  m.image_size = image_size;
  m.embedding_size = c.get_int("model.embedding_size");
  m.cnn_depth = c.get_int("model.cnn_depth");
  m.decoder_hidden = c.get_int("model.decoder_hidden");
  m.reward_hidden = c.get_int("model.reward_hidden");
  m.reward_scale = static_cast<float>(c.get_float("model.reward_scale"));
  m.min_std = static_cast<float>(c.get_float("model.min_std"));
  m.kl = {c.get_float("model.kl.alpha"),       c.get_float("model.kl.beta_x"),      c.get_float("model.kl.beta_y"),
          c.get_float("model.kl.beta_z"),      c.get_float("model.kl.free_nats_x"), c.get_float("model.kl.free_nats_y"),
          c.get_float("model.kl.free_nats_z"), c.get_float("model.kl.beta_free_nats_x")};
  m.kl.balance = c.get_float("model.kl.balance");
  m.conv_style.activation = c.get_string("model.cnn_activation") == "elu" ? model::ConvActivation::elu : model::ConvActivation::relu;
  m.conv_style.channel_norm = c.get_string("model.cnn_norm") == "channel";
  return m;
}

agent::PolicyConfig Networks::policy_config(const Config& c) {
  agent::PolicyConfig p;
  p.horizon = c.get_int("policy.horizon");
  p.discount = c.get_float("policy.discount");
  p.lambda = c.get_float("policy.lambda");
  p.actor_lr = c.get_float("policy.actor_lr");
  p.value_lr = c.get_float("policy.value_lr");
  p.grad_clip = c.get_float("policy.grad_clip");
  p.adam_eps = c.get_float("model.adam_eps");
  p.hidden = c.get_int("policy.hidden");
  p.actor_layers = c.get_int("policy.actor_layers");
  p.value_layers = c.get_int("policy.value_layers");
  p.mean_scale = c.get_float("policy.mean_scale");
  p.actor_entropy = c.get_float("policy.actor_entropy");
  p.init_std = c.get_float("policy.init_std");
  p.min_std = c.get_float("policy.min_std");
  return p;
}

Networks::Networks(const Config& c, int64_t action_dim, int image_size)
    : init_rng_(derive_seed(static_cast<uint64_t>(c.get_int("train.seed")), static_cast<uint64_t>(RunStream::ModelInit))),
      model(model_config(c, action_dim, image_size), init_rng_),
      policy(model, policy_config(c), init_rng_),
      model_optimizer(model.parameters(), nn::AdamOptions{.lr = c.get_float("model.lr"), .eps = c.get_float("model.adam_eps")}) {}

model::ObserveResult Networks::model_step(nn::Tape& tape, const model::SequenceBatch& batch, Rng& rng, double grad_clip) {
  tape.clear();
  model_optimizer.zero_grad();
  model::ObserveResult r = model.observe(tape, batch, rng);
  tape.backward(r.loss);
  r.grad_norm = nn::clip_grad_norm(model.parameters(), grad_clip);
  model_optimizer.step();
  return r;
}

void posterior_x_features(const model::ObserveResult& r, const model::LatentSizes& sizes, int64_t batch,
                          std::vector<float>& out) {
  out.resize(r.posteriors.size() * static_cast<size_t>(batch * sizes.x_feature()));
  float* dst = out.data();
  for (const auto& post : r.posteriors)
    for (int64_t b = 0; b < batch; ++b) {
      dst = std::copy_n(post.hx.data() + b * sizes.x_belief, sizes.x_belief, dst);
      dst = std::copy_n(post.sx.data() + b * sizes.x_state, sizes.x_state, dst);
    }
}

void to_model_batch(const ReplayBatch& replay, int image_size, model::SequenceBatch& out) {
  const int64_t frames = static_cast<int64_t>(replay.chunk) * replay.batch;
  out.time = replay.chunk;
  out.batch = replay.batch;
  out.images.resize(static_cast<size_t>(frames) * 3 * image_size * image_size);
  model::frames_to_model_input(replay.frames.data(), frames, image_size, out.images.data());
  out.actions = replay.actions;
  out.rewards = replay.rewards;
}

nn::TensorRefs Networks::parameter_tensors() const {
  nn::TensorRefs refs;
  add_named(refs, "model.", model.parameters());
  add_named(refs, "actor.", policy.actor().parameters());
  add_named(refs, "value.", policy.value_net().parameters());
  return refs;
}

void Networks::load_parameters(const nn::SafetensorsContent& content) {
  // Check everything first (nn::load_parameters checks one group), then copy.
  const auto m = under(content, "model."), a = under(content, "actor."), v = under(content, "value.");
  const size_t expected = model.parameters().size() + policy.actor().parameters().size() + policy.value_net().parameters().size();
  if (m.tensors.size() + a.tensors.size() + v.tensors.size() != content.tensors.size() || content.tensors.size() != expected)
    fail(DN_EFORMAT, "checkpoint holds " + std::to_string(content.tensors.size()) + " tensors, the networks have " +
                         std::to_string(expected) + " parameters");
  nn::load_parameters(m, model.parameters());
  nn::load_parameters(a, policy.actor().parameters());
  nn::load_parameters(v, policy.value_net().parameters());
}

void Networks::export_optimizers(nn::TensorRefs& tensors, nn::Metadata& metadata) const {
  model_optimizer.export_state("model_opt.", tensors, metadata);
  policy.actor_optimizer().export_state("actor_opt.", tensors, metadata);
  policy.value_optimizer().export_state("value_opt.", tensors, metadata);
}

void Networks::import_optimizers(const nn::SafetensorsContent& content) {
  model_optimizer.import_state("model_opt.", content.tensors, content.metadata);
  policy.actor_optimizer().import_state("actor_opt.", content.tensors, content.metadata);
  policy.value_optimizer().import_state("value_opt.", content.tensors, content.metadata);
}

Trainer::Trainer(const Config& config, const std::string& run_dir, int threads)
    : config_(config),
      run_dir_(run_dir),
      threads_(threads),
      replay_(1, 1, 1, 1) {
  config_.resolve_env_defaults();
  config_.validate();
  if (threads < 1) fail(DN_EINVAL, "threads must be >= 1");
  nn::set_num_threads(threads);
  // Intermediate gradients are recycled during backward (parameter gradients are bitwise the same):
  // it lowers peak memory by about a quarter (bench train).
  tape_.set_release_grads(true);
  const uint64_t root = static_cast<uint64_t>(config_.get_int("train.seed"));
  env_ = make_run_env(config_, derive_seed(root, static_cast<uint64_t>(RunStream::CollectEnv)), EpisodeUse::Train);
  info_ = env_->info();
  nets_ = std::make_unique<Networks>(config_, info_.action_dim, info_.obs_height);
  replay_ = ReplayBuffer(info_.obs_height, info_.obs_width, info_.obs_channels, info_.action_dim);
  replay_rng_.reseed(derive_seed(root, static_cast<uint64_t>(RunStream::Replay)));
  explore_rng_.reseed(derive_seed(root, static_cast<uint64_t>(RunStream::Exploration)));
  noise_rng_.reseed(derive_seed(root, static_cast<uint64_t>(RunStream::TrainNoise)));
  obs_.resize(env_->observation_size());
  acting_.reset(nets_->model.config().sizes, info_.action_dim);

  if (!run_dir_.empty()) {
    std::error_code ec;
    fs::create_directories(fs::path(run_dir_) / "replay", ec);
    if (ec) fail(DN_EIO, "cannot create run directory " + run_dir_ + ": " + ec.message());
    lock_ = RunDirLock(run_dir_);
    const std::string latest = latest_checkpoint(run_dir_);
    if (!latest.empty()) {
      load_checkpoint(latest);
      resumed_ = true;
    } else {
      write_file_atomic((fs::path(run_dir_) / "config.toml").string(), config_.to_toml());
    }
  }
}

Trainer::~Trainer() = default;

void Trainer::train_round(Metrics& metrics) {
  const auto start = std::chrono::steady_clock::now();
  const int64_t iterations = config_.get_int("train.iterations");
  const int B = static_cast<int>(config_.get_int("train.batch_size"));
  const int L = static_cast<int>(config_.get_int("train.chunk_length"));
  const auto& sizes = nets_->model.config().sizes;
  const double clip = config_.get_float("model.grad_clip");
  const int augment_shift = static_cast<int>(config_.get_int("model.augment_shift"));
  model::LossTerms sum{};
  agent::PolicyTerms policy_sum{};
  double model_grad_norm_sum = 0;
  std::vector<float> start_features;
  for (int64_t it = 0; it < iterations; ++it) {
    auto t = std::chrono::steady_clock::now();
    replay_.sample(B, L, replay_rng_, replay_batch_);
    random_shift_chunks(replay_batch_, info_.obs_height, info_.obs_width, info_.obs_channels, augment_shift, replay_rng_);
    to_model_batch(replay_batch_, info_.obs_height, batch_);
    time_.replay += seconds_since(t);

    // World-model step (its optimiser steps before the policy's, as the reference code does).
    t = std::chrono::steady_clock::now();
    model::ObserveResult r = nets_->model_step(tape_, batch_, noise_rng_, clip);
    time_.model_update += seconds_since(t);

    // Policy step from every posterior x state, detached (values copied before the tape is reused).
    posterior_x_features(r, sizes, B, start_features);
    t = std::chrono::steady_clock::now();
    const agent::PolicyTerms p = nets_->policy.update(tape_, start_features, static_cast<int64_t>(L) * B, noise_rng_);
    time_.policy_update += seconds_since(t);
    ++updates_;
    model_grad_norm_sum += r.grad_norm;
    sum += r.terms;
    policy_sum += p;
  }
  const double seconds = seconds_since(start);
  const double n = static_cast<double>(iterations);
  metrics.insert(metrics.end(), {{"train/loss/total", sum.total / n},
                                 {"train/loss/obs", sum.obs_nll / n},
                                 {"train/loss/reward", sum.reward_nll / n},
                                 {"train/loss/kl_x", sum.kl_x / n},
                                 {"train/loss/kl_y", sum.kl_y / n},
                                 {"train/loss/kl_z", sum.kl_z / n},
                                 {"train/mse/obs", sum.obs_mse / n},
                                 {"train/mse/reward", sum.reward_mse / n},
                                 {"train/mse/reward_x", sum.reward_x_mse / n},
                                 {"train/policy/actor_loss", policy_sum.actor_loss / n},
                                 {"train/policy/value_loss", policy_sum.value_loss / n},
                                 {"train/policy/imagined_reward", policy_sum.imagined_reward / n},
                                 {"train/policy/imagined_value", policy_sum.imagined_value / n},
                                 {"train/policy/actor_std", policy_sum.actor_std / n},
                                 {"train/policy/action_abs", policy_sum.action_abs / n},
                                 {"train/grad_norm/model", model_grad_norm_sum / n},
                                 {"train/grad_norm/actor", policy_sum.actor_grad_norm / n},
                                 {"train/grad_norm/value", policy_sum.value_grad_norm / n},
                                 {"train/updates", static_cast<double>(updates_)},
                                 {"train/updates_per_s", n / seconds}});
  if (config_.get_float("policy.actor_entropy") > 0) metrics.push_back({"train/policy/entropy", policy_sum.entropy / n});
}

EvalResult Trainer::evaluate(int episodes, uint64_t seed, agent::ActionMode mode,
                             const std::function<void(int, const uint8_t*)>& on_frame) {
  if (episodes < 1) fail(DN_EINVAL, "evaluate: episodes must be >= 1");
  EvalResult result;
  nn::Tape tape;
  Rng policy_rng(derive_seed(seed, static_cast<uint64_t>(RunStream::Eval)));
  std::vector<float> action(static_cast<size_t>(info_.action_dim));
  for (int e = 0; e < episodes; ++e) {
    // Each test episode has its own env seed (the reference code's identical test seeds are a bug).
    auto env = make_run_env(config_, derive_seed(seed, static_cast<uint64_t>(e)));
    std::vector<uint8_t> obs(env->observation_size());
    agent::ActingState state;
    state.reset(nets_->model.config().sizes, info_.action_dim);
    env->reset(obs.data(), obs.size());
    if (on_frame) on_frame(e, obs.data());
    double total = 0;
    envs::StepOutcome out;
    do {
      agent::act(nets_->model, nets_->policy.actor(), state, obs.data(), mode, 0.0, tape, policy_rng, action.data());
      out = env->step(action.data(), action.size(), obs.data(), obs.size());
      total += out.reward;
      if (on_frame) on_frame(e, obs.data());
    } while (!out.truncated && !out.terminated);
    result.returns.push_back(total);
  }
  double sum = 0, sq = 0;
  for (double r : result.returns) sum += r;
  result.mean = sum / episodes;
  for (double r : result.returns) sq += (r - result.mean) * (r - result.mean);
  result.stddev = std::sqrt(sq / episodes);
  return result;
}

void Trainer::test_round(Metrics& metrics) {
  const auto start = std::chrono::steady_clock::now();
  const EvalResult r = evaluate(static_cast<int>(config_.get_int("test.episodes")),
                                derive_seed(static_cast<uint64_t>(config_.get_int("test.seed")), static_cast<uint64_t>(test_rounds_)),
                                test_mode());
  ++test_rounds_;
  double lo = r.returns.front(), hi = r.returns.front();
  for (double x : r.returns) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  metrics.insert(metrics.end(), {{"eval/return_mean", r.mean}, {"eval/return_std", r.stddev}, {"eval/return_min", lo},
                                 {"eval/return_max", hi}, {"eval/episodes", static_cast<double>(r.returns.size())}});
  if (has_region_eval(config_)) {
    // The same 100 random-action frames every round (made once from the test seed): does the model
    // reconstruct the agent, and does x hold it (the signal decode)?
    const uint64_t seed = region_eval_seed(config_);
    if (!region_set_) region_set_ = std::make_unique<RegionSet>(collect_region_set(config_, seed, std::min<int64_t>(100, info_.max_episode_steps)));
    const analysis::RegionErrors e = region_errors(nets_->model, *region_set_, seed);
    metrics.insert(metrics.end(), {{"eval/region_mse/foreground", e.foreground}, {"eval/region_mse/background", e.background}});
    if (e.signal_foreground) metrics.push_back({"eval/region_mse/signal_foreground", *e.signal_foreground});
    if (e.noise_background) metrics.push_back({"eval/region_mse/noise_background", *e.noise_background});
  }
  analysis::write_run_plot(run_dir_, static_cast<double>(env_steps_), metrics);  // RUN/plot.png; never throws
  time_.test += seconds_since(start);
}

void Trainer::agent_step() {
  const auto start = std::chrono::steady_clock::now();
  std::vector<float> action(static_cast<size_t>(info_.action_dim));
  if (env_steps_ < config_.get_int("train.prefill_steps")) {
    for (auto& a : action) a = static_cast<float>(explore_rng_.uniform(-1, 1));
  } else {
    agent::act(nets_->model, nets_->policy.actor(), acting_, obs_.data(), agent::ActionMode::Explore,
               config_.get_float("train.exploration_noise"), tape_, explore_rng_, action.data());
  }
  const auto acted = std::chrono::steady_clock::now();
  time_.act += std::chrono::duration<double>(acted - start).count();
  const envs::StepOutcome out = env_->step(action.data(), action.size(), obs_.data(), obs_.size());
  const auto stepped = std::chrono::steady_clock::now();
  time_.env += std::chrono::duration<double>(stepped - acted).count();
  replay_.add_step(action.data(), static_cast<float>(out.reward), obs_.data());
  env_steps_ += out.control_steps;  // env steps count after the action repeat, as the paper does
  episode_return_ += out.reward;
  if (out.truncated || out.terminated) {
    replay_.end_episode();
    if (!run_dir_.empty()) save_episode(episode_path(run_dir_, episodes_), replay_.episodes().back(), info_);
    ++episodes_;
  }
  time_.replay += seconds_since(stepped);
  collect_seconds_ += seconds_since(start);
}

void Trainer::log(const Metrics& metrics) {
  last_metrics_ = metrics;
  if (run_dir_.empty()) return;
  std::ofstream out(fs::path(run_dir_) / "metrics.jsonl", std::ios::app);
  out << metrics_to_json(metrics) << "\n";
  if (!out) fail(DN_EIO, "cannot append to " + (fs::path(run_dir_) / "metrics.jsonl").string());
}

bool Trainer::run(int64_t total_env_steps, const ProgressFn& progress, const std::atomic<bool>* stop) {
  const int64_t prefill = config_.get_int("train.prefill_steps");
  const int64_t train_interval = config_.get_int("train.interval");
  const int64_t test_interval = config_.get_int("test.interval");
  const int64_t checkpoint_interval = config_.get_int("checkpoint.interval");
  const int chunk = static_cast<int>(config_.get_int("train.chunk_length"));
  const auto start = std::chrono::steady_clock::now();
  time_ = {};
  bool stopping = false;
  while (env_steps_ < total_env_steps || env_->episode_running()) {
    if (!env_->episode_running()) {
      // Episode boundary: the only place where the run stops and checkpoints, so a resumed run
      // continues exactly where this one left off.
      if (stopping || (stop && stop->load())) {
        if (!run_dir_.empty()) save_checkpoint();
        return finish_run(false, seconds_since(start), progress);
      }
      if (!run_dir_.empty() && env_steps_ - last_checkpoint_ >= checkpoint_interval) save_checkpoint();
      if (env_steps_ >= total_env_steps) break;
      env_->reset(obs_.data(), obs_.size());
      replay_.begin_episode(obs_.data());
      acting_.reset(nets_->model.config().sizes, info_.action_dim);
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
      if (progress && !progress(metrics)) stopping = true;
    }
    agent_step();
    if (!env_->episode_running()) {
      Metrics episode{{"env_steps", static_cast<double>(env_steps_)},
                      {"episode/return", episode_return_},
                      {"episode/length", static_cast<double>(info_.max_episode_steps)},
                      {"episode/count", static_cast<double>(episodes_)},
                      {"fps/collect", static_cast<double>(env_steps_) / std::max(collect_seconds_, 1e-9)}};
      log(episode);
      if (progress && !progress(episode)) stopping = true;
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
  log(m);
  if (progress) progress(m);  // the run is over: its answer no longer matters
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
  write_checkpoint(run_dir_, *nets_, config_, s);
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
  env_steps_ = s.env_steps;
  updates_ = s.updates;
  episodes_ = s.episodes;
  test_rounds_ = s.test_rounds;
  last_train_ = s.last_train;
  last_test_ = s.last_test;
  last_checkpoint_ = s.env_steps;
  if (s.rng_words.size() != 3 * Rng::kSavedWords) fail(DN_EFORMAT, "checkpoint " + dir + ": bad RNG state");
  const uint64_t* in = s.rng_words.data();
  replay_rng_.load(in);
  explore_rng_.load(in);
  noise_rng_.load(in);
  env_->load_random_state(s.env_random_state);
  std::vector<ReplayBuffer::Episode> episodes;
  for (int64_t e = 0; e < episodes_; ++e) episodes.push_back(load_episode(episode_path(run_dir_, e), info_));
  replay_.restore(std::move(episodes));
}

}  // namespace dn::train
