#include "bench/train_bench.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "core/error.h"
#include "nn/bench.h"
#include "nn/safetensors.h"
#include "nn/threads.h"
#include "train/networks.h"
#include "train/run_streams.h"
#include "train/trainer.h"

namespace dn::bench {

using train::Config;
using train::Networks;
using train::RunStream;

double peak_rss_mb() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return 0.0;
  char line[256];
  double kib = 0.0;
  while (std::fgets(line, sizeof line, f))
    if (std::strncmp(line, "VmHWM:", 6) == 0) {
      kib = std::atof(line + 6);
      break;
    }
  std::fclose(f);
  return kib / 1024.0;
}

bool reset_peak_rss() {
  std::FILE* f = std::fopen("/proc/self/clear_refs", "w");
  if (!f) return false;
  const bool ok = std::fputs("5", f) >= 0;
  return std::fclose(f) == 0 && ok;
}

namespace {

// One benchmark configuration: the networks, their optimisers and a synthetic batch, built from the
// options alone (seeded), so the PyTorch reference can be given the same case (write_torch_case).
struct BenchCase {
  Config config;
  int64_t B = 0, L = 0;
  static constexpr int S = 64;
  std::unique_ptr<Networks> nets;
  std::vector<uint8_t> frames;  // [L, B, S, S, 3] uint8, time-major as ReplayBuffer::sample gives them
  model::SequenceBatch batch;
  std::vector<float> start_features;  // [L * B, signal]: the policy's start states
  Rng noise_rng;

  explicit BenchCase(const TrainBenchOptions& o) {
    if (o.threads < 1 || o.repeats < 1 || o.action_dim < 1)
      fail(DN_EINVAL, "bench train: threads, repeats and action_dim must be >= 1");
    config = Config::preset(o.preset);
    if (!o.model.empty()) config.apply_model_variant(o.model, o.preset);
    if (o.batch > 0) config.set("train.batch_size", std::to_string(o.batch));
    if (o.chunk > 0) config.set("train.chunk_length", std::to_string(o.chunk));
    for (const auto& s : o.settings) config.set(s);
    config.resolve_env_defaults();
    config.validate();
    B = config.get_int("train.batch_size");
    L = config.get_int("train.chunk_length");
    nets = std::make_unique<Networks>(config, o.action_dim, S);
    Rng data_rng(derive_seed(o.seed, 101));
    noise_rng.reseed(derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise)));
    // Actions [L, B, A] in [-1, 1], rewards [L, B] in [0, 1]; frames converted inside each timed model
    // update, as the trainer does.
    frames.resize(static_cast<size_t>(L * B * S * S * 3));
    for (auto& v : frames) v = static_cast<uint8_t>(data_rng.below(256));
    batch.time = L;
    batch.batch = B;
    batch.images.resize(static_cast<size_t>(L * B * 3 * S * S));
    batch.actions.resize(static_cast<size_t>(L * B * o.action_dim));
    batch.rewards.resize(static_cast<size_t>(L * B));
    for (auto& a : batch.actions) a = static_cast<float>(data_rng.uniform(-1.0, 1.0));
    for (auto& r : batch.rewards) r = static_cast<float>(data_rng.uniform());
  }
  model::ModelStep model_update(nn::Tape& tape) {
    model::frames_to_model_input(frames.data(), L * B, S, batch.images.data());
    model::ModelStep r = nets->model->step(tape, batch, noise_rng, true);
    start_features = r.signal;
    return r;
  }
  model::Metrics policy_update(nn::Tape& tape) {
    return nets->policy->update(tape, agent::PolicyBatch{L, B, start_features.data(), batch.actions.data()}, noise_rng);
  }
};

}  // namespace

bool run_train_benchmarks(const TrainBenchOptions& o, const std::function<bool(const TrainBenchRow&)>& on_row) {
  BenchCase c(o);
  const double peak = nn::measure_gemm_peak_gflops(o.threads);
  reset_peak_rss();  // the peak's matrices are not the rows' memory
  nn::set_num_threads(o.threads);
  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  auto emit = [&](const char* name, const nn::Timing& t) {
    return on_row(TrainBenchRow{name, c.B, c.L, o.threads, o.repeats, t.median, t.min, peak_rss_mb(), t.flops, peak});
  };
  if (o.model_update) {
    if (!emit("model_update", nn::time_runs(o.repeats, [&] { c.model_update(tape); }))) return false;
  } else if (o.policy_update) {
    // Start states from a forward pass only, on a tape that is freed before the policy row; the peak of
    // that pass is not the policy's, so VmHWM restarts after it (PyTorch takes them under no_grad).
    model::frames_to_model_input(c.frames.data(), c.L * c.B, BenchCase::S, c.batch.images.data());
    {
      nn::Tape forward_tape;
      c.start_features = c.nets->model->step(forward_tape, c.batch, c.noise_rng, false).signal;
    }
    reset_peak_rss();
  }
  if (o.policy_update && !emit("policy_update", nn::time_runs(o.repeats, [&] { c.policy_update(tape); }))) return false;
  return true;
}

void write_torch_case(const TrainBenchOptions& o, const std::string& path) {
  BenchCase c(o);
  nn::set_num_threads(o.threads);
  // Parameters before the updates, copied (the updates change them in place).
  std::vector<std::pair<std::string, nn::Tensor>> before;
  for (const auto& [name, t] : c.nets->parameter_tensors()) before.emplace_back("before." + name, *t);
  const uint64_t noise_seed = derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise));
  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  const model::ModelStep r = c.model_update(tape);
  const nn::Tensor start(nn::Shape{c.L * c.B, c.nets->model->signal_size()}, c.start_features);
  const model::Metrics p = c.policy_update(tape);
  auto term = [](const model::Metrics& m, const std::string& name) {
    for (const auto& [n, v] : m)
      if (n == name) return v;
    return 0.0;  // a term this family or learner does not have
  };

  const int64_t A = o.action_dim, S = BenchCase::S;
  const nn::Tensor images(nn::Shape{c.L * c.B, 3, S, S}, c.batch.images), actions(nn::Shape{c.L, c.B, A}, c.batch.actions),
      rewards(nn::Shape{c.L, c.B}, c.batch.rewards);
  nn::TensorRefs tensors{{"batch.images", &images}, {"batch.actions", &actions}, {"batch.rewards", &rewards},
                         {"policy.start", &start}};
  for (const auto& [name, t] : before) tensors.emplace_back(name, &t);
  for (const auto& [name, t] : c.nets->parameter_tensors()) tensors.emplace_back("after." + name, t);
  auto number = [](double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return std::string(buf);
  };
  nn::Metadata meta{{"config", c.config.to_toml()},
                    {"action_dim", std::to_string(A)},
                    {"image_size", std::to_string(S)},
                    {"noise_seed", std::to_string(noise_seed)},
                    {"model.total", number(term(r.terms, "loss/total"))},
                    {"model.obs_nll", number(term(r.terms, "loss/obs"))},
                    {"model.reward_nll", number(term(r.terms, "loss/reward"))},
                    {"model.kl_x", number(term(r.terms, "loss/kl_x"))},
                    {"model.kl_y", number(term(r.terms, "loss/kl_y"))},
                    {"model.kl_z", number(term(r.terms, "loss/kl_z"))},
                    {"model.grad_norm", number(r.grad_norm)},
                    {"policy.actor_loss", number(term(p, "policy/actor_loss"))},
                    {"policy.value_loss", number(term(p, "policy/value_loss"))},
                    {"policy.actor_grad_norm", number(term(p, "grad_norm/actor"))},
                    {"policy.value_grad_norm", number(term(p, "grad_norm/value"))},
                    {"policy.imagined_reward", number(term(p, "policy/imagined_reward"))},
                    {"policy.entropy", number(term(p, "policy/entropy"))}};
  nn::save_safetensors(path, tensors, meta);
}

}  // namespace dn::bench
