#include "bench/train_bench.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <vector>

#include "core/error.h"
#include "core/file_io.h"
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

// The configuration of a row: the preset, a model variant ("" keeps the preset's), `fixed` settings of the
// row, then the options' batch, chunk and settings; resolved and validated.
Config bench_config(const TrainBenchOptions& o, const std::string& variant, const std::vector<std::string>& fixed) {
  if (o.threads < 1 || o.repeats < 1 || o.action_dim < 1)
    fail(DN_EINVAL, "bench train: threads, repeats and action_dim must be >= 1");
  Config config = Config::preset(o.preset);
  if (!variant.empty()) config.apply_model_variant(variant, o.preset);
  for (const auto& s : fixed) config.set(s);
  if (o.batch > 0) config.set("train.batch_size", std::to_string(o.batch));
  if (o.chunk > 0) config.set("train.chunk_length", std::to_string(o.chunk));
  for (const auto& s : o.settings) config.set(s);
  config.resolve_env_defaults();
  config.validate();
  return config;
}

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
    config = bench_config(o, o.model, {});
    B = train::run_settings(config).train.batch_size;
    L = train::run_settings(config).train.chunk_length;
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

// The configuration of a SAC row: the preset's state variant, or the preset (and --model) with policy.kind = sac.
Config sac_config(const TrainBenchOptions& o, bool state) {
  if (state && o.state_dim < 1) fail(DN_EINVAL, "bench train: state_dim must be >= 1");
  return state ? bench_config(o, "state", {}) : bench_config(o, o.model, {"policy.kind=sac"});
}

// A SAC row's case: the learner and a fixed synthetic batch of L x B steps, as the trainer hands
// them to PolicyLearner::update. Latent SAC (policy.kind = sac on the preset's world model): signal
// features [L * B, signal] drawn N(0, 1), the rewards are the family's r_x of the next features (computed
// inside the update). State SAC (apply_model_variant("state")): env states [L * B, state_dim] N(0, 1) and
// env rewards U(0, 1). Actions U(-1, 1) for both.
struct SacCase {
  bool state = false;
  Config config;
  int64_t B = 0, L = 0, F = 0, A = 0;
  std::unique_ptr<Networks> nets;
  std::vector<float> signal, actions, rewards;
  Rng noise_rng;

  SacCase(const TrainBenchOptions& o, bool state_sac) : state(state_sac), A(o.action_dim) {
    config = sac_config(o, state);
    B = train::run_settings(config).train.batch_size;
    L = train::run_settings(config).train.chunk_length;
    nets = std::make_unique<Networks>(config, A, BenchCase::S, state ? o.state_dim : 0);
    F = state ? o.state_dim : nets->model->signal_size();
    Rng data_rng(derive_seed(o.seed, 102));
    noise_rng.reseed(derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise)));
    signal.resize(static_cast<size_t>(L * B * F));
    actions.resize(static_cast<size_t>(L * B * A));
    rewards.resize(static_cast<size_t>(L * B));
    for (auto& v : signal) v = static_cast<float>(data_rng.normal());
    for (auto& a : actions) a = static_cast<float>(data_rng.uniform(-1.0, 1.0));
    for (auto& r : rewards) r = static_cast<float>(data_rng.uniform());
  }
  const char* name() const { return state ? "state_sac_update" : "latent_sac_update"; }
  model::Metrics update(nn::Tape& tape) {
    return nets->policy->update(tape, agent::PolicyBatch{L, B, signal.data(), actions.data(), state ? rewards.data() : nullptr},
                                noise_rng);
  }
};

// A pixel baseline's row: its variant's config, the learner and B transitions of random frame stacks.
struct PixelCase {
  std::string kind;
  Config config;
  int64_t B = 0, L = 0, A = 0, S = 0;  // L: the window of stacked steps (2: a transition; PI-SAC 5)
  std::unique_ptr<Networks> nets;
  std::vector<uint8_t> pixels;
  std::vector<float> actions, rewards;
  Rng noise_rng;

  PixelCase(const TrainBenchOptions& o, const std::string& method) : kind(method), A(o.action_dim) {
    // PI-SAC: a whole update (SAC, then CEB), not one of the CEB-only warm-up updates (--set
    // policy.pisac.initial_feature_steps=N > 0 times those).
    config = bench_config(o, method, method == "pisac" ? std::vector<std::string>{"policy.pisac.initial_feature_steps=0"}
                                                        : std::vector<std::string>{});
    const train::RunSettings s = train::run_settings(config);
    B = s.train.batch_size;
    L = s.train.chunk_length;
    S = s.env.image_size;
    nets = std::make_unique<Networks>(config, A, static_cast<int>(S), 0);
    Rng data_rng(derive_seed(o.seed, 103));
    noise_rng.reseed(derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise)));
    pixels.resize(static_cast<size_t>(L * B * 3 * nets->frames() * S * S));
    for (auto& p : pixels) p = static_cast<uint8_t>(data_rng.below(256));
    actions.assign(static_cast<size_t>(L * B * A), 0.0f);
    rewards.assign(static_cast<size_t>(L * B), 0.0f);
    for (int64_t i = B * A; i < L * B * A; ++i) actions[static_cast<size_t>(i)] = static_cast<float>(data_rng.uniform(-1.0, 1.0));
    for (int64_t i = B; i < L * B; ++i) rewards[static_cast<size_t>(i)] = static_cast<float>(data_rng.uniform());
  }
  std::string name() const { return kind + "_update"; }
  model::Metrics update(nn::Tape& tape) {
    return nets->policy->update(tape, agent::PolicyBatch{L, B, nullptr, actions.data(), rewards.data(), pixels.data()}, noise_rng);
  }
};

double term(const model::Metrics& m, const std::string& name) {
  for (const auto& [n, v] : m)
    if (n == name) return v;
  return 0.0;  // a term this family or learner does not have
}

std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return std::string(buf);
}

// Copies of the parameters under "before.<name>", taken before an update changes them in place.
std::vector<std::pair<std::string, nn::Tensor>> parameters_before(const Networks& nets) {
  std::vector<std::pair<std::string, nn::Tensor>> before;
  for (const auto& [name, t] : nets.parameter_tensors()) before.emplace_back("before." + name, *t);
  return before;
}

// The SAC reference's case (bench/torch/sac_torch.py): see write_torch_case.
void write_sac_case(const TrainBenchOptions& o, bool state, const std::string& path) {
  SacCase c(o, state);
  nn::set_num_threads(o.threads);
  const auto before = parameters_before(*c.nets);
  const uint64_t noise_seed = derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise));
  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  const model::Metrics m = c.update(tape);
  const nn::Tensor signal(nn::Shape{c.L * c.B, c.F}, c.signal), actions(nn::Shape{c.L, c.B, c.A}, c.actions),
      rewards(nn::Shape{c.L, c.B}, c.rewards);
  nn::TensorRefs tensors{{"sac.signal", &signal}, {"batch.actions", &actions}, {"batch.rewards", &rewards}};
  for (const auto& [name, t] : before) tensors.emplace_back(name, &t);
  for (const auto& [name, t] : c.nets->parameter_tensors()) tensors.emplace_back("after." + name, t);
  nn::Metadata meta{{"case", c.name()},
                    {"config", c.config.to_toml()},
                    {"action_dim", std::to_string(c.A)},
                    {"state_dim", std::to_string(state ? c.F : 0)},
                    {"image_size", std::to_string(BenchCase::S)},
                    {"noise_seed", std::to_string(noise_seed)}};
  for (const char* key : {"q_loss", "actor_loss", "alpha_loss", "alpha", "q_mean", "target_mean", "log_prob", "reward"})
    meta.emplace(std::string("sac.") + key, number(term(m, std::string("policy/") + key)));
  meta.emplace("sac.actor_grad_norm", number(term(m, "grad_norm/actor")));
  meta.emplace("sac.q_grad_norm", number(term(m, "grad_norm/q")));
  nn::save_safetensors(path, tensors, meta);
}

// A pixel baseline's case (bench/torch/pixel_torch.py): see write_torch_case.
void write_pixel_case(const TrainBenchOptions& o, const std::string& method, const std::string& path) {
  PixelCase c(o, method);
  nn::set_num_threads(o.threads);
  const auto before = parameters_before(*c.nets);
  const uint64_t noise_seed = derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise));
  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  const model::Metrics m = c.update(tape);
  const int64_t C = 3 * c.nets->frames();
  const nn::ByteTensor pixels{nn::Shape{c.L, c.B, C, c.S, c.S}, c.pixels};
  const nn::Tensor actions(nn::Shape{c.L, c.B, c.A}, c.actions), rewards(nn::Shape{c.L, c.B}, c.rewards);
  nn::TensorRefs tensors{{"batch.actions", &actions}, {"batch.rewards", &rewards}};
  for (const auto& [name, t] : before) tensors.emplace_back(name, &t);
  // After the update: every parameter, and the gradient it holds (that of its last step in the update; the
  // targets' stay zero), under "grad.<name>".
  std::vector<nn::Parameter*> params;
  for (const auto& [group, ps] : c.nets->policy->parameter_groups()) params.insert(params.end(), ps.begin(), ps.end());
  const nn::TensorRefs after = c.nets->parameter_tensors();
  if (after.size() != params.size()) fail(DN_ESTATE, "bench train: the pixel learner's parameters are not its groups'");
  std::vector<std::string> grad_names;
  for (size_t i = 0; i < after.size(); ++i) {
    if (after[i].second != &params[i]->value) fail(DN_ESTATE, "bench train: the pixel learner's parameters are not its groups'");
    tensors.emplace_back("after." + after[i].first, after[i].second);
    grad_names.push_back("grad." + after[i].first);
  }
  for (size_t i = 0; i < after.size(); ++i) tensors.emplace_back(grad_names[i], &params[i]->grad);
  nn::Metadata meta{{"case", c.name()},
                    {"config", c.config.to_toml()},
                    {"action_dim", std::to_string(c.A)},
                    {"image_size", std::to_string(c.S)},
                    {"frames", std::to_string(c.nets->frames())},
                    {"noise_seed", std::to_string(noise_seed)}};
  // Every metric of the update, under its own name ("pixel.policy/q_loss", "pixel.grad_norm/critic", ...).
  for (const auto& [name, v] : m) meta.emplace("pixel." + name, number(v));
  write_file(path, nn::encode_safetensors(tensors, meta, {{"batch.pixels", &pixels}}));
}

// The model_update and policy_update rows of one BenchCase.
template <class Emit>
bool run_iteration_rows(const TrainBenchOptions& o, BenchCase& c, nn::Tape& tape, const Emit& emit_row) {
  auto emit = [&](const char* name, const nn::Timing& t) { return emit_row(name, c.B, c.L, t); };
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
  return !o.policy_update || emit("policy_update", nn::time_runs(o.repeats, [&] { c.policy_update(tape); }));
}

void write_iteration_case(const TrainBenchOptions& o, const std::string& path) {
  BenchCase c(o);
  nn::set_num_threads(o.threads);
  // Parameters before the updates, copied (the updates change them in place).
  const auto before = parameters_before(*c.nets);
  const uint64_t noise_seed = derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise));
  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  const model::ModelStep r = c.model_update(tape);
  const nn::Tensor start(nn::Shape{c.L * c.B, c.nets->model->signal_size()}, c.start_features);
  const model::Metrics p = c.policy_update(tape);

  const int64_t A = o.action_dim, S = BenchCase::S;
  const nn::Tensor images(nn::Shape{c.L * c.B, 3, S, S}, c.batch.images), actions(nn::Shape{c.L, c.B, A}, c.batch.actions),
      rewards(nn::Shape{c.L, c.B}, c.batch.rewards);
  nn::TensorRefs tensors{{"batch.images", &images}, {"batch.actions", &actions}, {"batch.rewards", &rewards},
                         {"policy.start", &start}};
  for (const auto& [name, t] : before) tensors.emplace_back(name, &t);
  for (const auto& [name, t] : c.nets->parameter_tensors()) tensors.emplace_back("after." + name, t);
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
                    {"policy.entropy", number(term(p, "policy/entropy"))},
                    {"model.family", c.nets->model->family()}};
  // Every term of the family's update (the TIA reference, bench/torch/tia_torch.py, checks all of them).
  for (const auto& [name, v] : r.terms) meta.emplace("model.terms." + name, number(v));
  nn::save_safetensors(path, tensors, meta);
}

}  // namespace

bool run_train_benchmarks(const TrainBenchOptions& o, const std::function<bool(const TrainBenchRow&)>& on_row) {
  // Every selected row's configuration is checked before the first is timed.
  std::optional<BenchCase> iteration;
  if (o.model_update || o.policy_update) iteration.emplace(o);
  if (o.latent_sac_update) sac_config(o, false);
  if (o.state_sac_update) sac_config(o, true);
  if (o.curl_update) bench_config(o, "curl", {});
  if (o.dbc_update) bench_config(o, "dbc", {});
  if (o.pisac_update) bench_config(o, "pisac", {});
  const double peak = nn::measure_gemm_peak_gflops(o.threads);
  reset_peak_rss();  // the peak's matrices are not the rows' memory
  nn::set_num_threads(o.threads);
  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  auto emit = [&](const char* name, int64_t B, int64_t L, const nn::Timing& t) {
    return on_row(TrainBenchRow{name, B, L, o.threads, o.repeats, t.median, t.min, peak_rss_mb(), t.flops, peak});
  };
  if (iteration && !run_iteration_rows(o, *iteration, tape, emit)) return false;
  iteration.reset();
  for (bool state : {false, true}) {
    if (!(state ? o.state_sac_update : o.latent_sac_update)) continue;
    SacCase c(o, state);
    if (!emit(c.name(), c.B, c.L, nn::time_runs(o.repeats, [&] { c.update(tape); }))) return false;
  }
  for (const auto& [method, on] : {std::pair{"curl", o.curl_update}, {"dbc", o.dbc_update}, {"pisac", o.pisac_update}}) {
    if (!on) continue;
    reset_peak_rss();
    PixelCase c(o, method);
    const std::string name = c.name();
    if (!emit(name.c_str(), c.B, c.L, nn::time_runs(o.repeats, [&] { c.update(tape); }))) return false;
  }
  return true;
}

void write_torch_case(const TrainBenchOptions& o, const std::string& path) {
  const int pixel_rows = int{o.curl_update} + int{o.dbc_update} + int{o.pisac_update};
  if (pixel_rows > 0) {
    if (pixel_rows > 1 || o.model_update || o.policy_update || o.latent_sac_update || o.state_sac_update)
      fail(DN_EINVAL, "bench train: a PyTorch case is of one pixel-baseline row alone");
    write_pixel_case(o, o.curl_update ? "curl" : o.dbc_update ? "dbc" : "pisac", path);
    return;
  }
  if (o.latent_sac_update || o.state_sac_update) {
    if (o.model_update || o.policy_update || (o.latent_sac_update && o.state_sac_update))
      fail(DN_EINVAL, "bench train: a PyTorch case is of one SAC row alone, or of the model and policy updates");
    write_sac_case(o, o.state_sac_update, path);
    return;
  }
  write_iteration_case(o, path);
}

}  // namespace dn::bench
