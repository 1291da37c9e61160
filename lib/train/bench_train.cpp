#include "train/bench_train.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "core/error.h"
#include "nn/bench.h"
#include "nn/flops.h"
#include "nn/threads.h"
#include "train/trainer.h"

namespace dn::train {

namespace {

struct Timing {
  double median, min;
  double flops;  // counted in the warm-up (every update runs the same products)
};

// Median and minimum milliseconds of `repeats` runs after one warm-up (which also grows the tape arenas).
template <typename Fn>
Timing time_runs(int repeats, Fn&& run) {
  const double before = nn::gemm_flops();
  run();
  const double flops = nn::gemm_flops() - before;
  std::vector<double> ms;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    run();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return {ms[ms.size() / 2], ms.front(), flops};
}

}  // namespace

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

bool run_train_benchmarks(const TrainBenchOptions& o, const std::function<bool(const TrainBenchRow&)>& on_row) {
  if (o.threads < 1 || o.repeats < 1 || o.action_dim < 1)
    fail(DN_EINVAL, "bench train: threads, repeats and action_dim must be >= 1");
  Config config = Config::preset(o.preset);
  if (!o.model.empty()) config.apply_model_variant(o.model);
  if (o.batch > 0) config.set("train.batch_size", std::to_string(o.batch));
  if (o.chunk > 0) config.set("train.chunk_length", std::to_string(o.chunk));
  for (const auto& s : o.settings) config.set(s);
  config.resolve_env_defaults();
  config.validate();
  const int64_t B = config.get_int("train.batch_size"), L = config.get_int("train.chunk_length");
  const int S = 64;
  const double peak = nn::measure_gemm_peak_gflops(o.threads);
  reset_peak_rss();  // the peak's matrices are not the rows' memory
  nn::set_num_threads(o.threads);

  Networks nets(config, o.action_dim, S);
  const auto& sizes = nets.model.config().sizes;
  const double clip = config.get_float("model.grad_clip");
  Rng data_rng(derive_seed(o.seed, 101)), noise_rng(derive_seed(o.seed, static_cast<uint64_t>(RunStream::TrainNoise)));

  // Synthetic replay chunks, time-major as ReplayBuffer::sample gives them: uint8 frames [L, B, S, S, 3],
  // actions [L, B, A] in [-1, 1], rewards [L, B] in [0, 1]. Converted to model input inside each timed
  // update, as the trainer does.
  std::vector<uint8_t> frames(static_cast<size_t>(L * B * S * S * 3));
  for (auto& v : frames) v = static_cast<uint8_t>(data_rng.below(256));
  model::SequenceBatch batch;
  batch.time = L;
  batch.batch = B;
  batch.images.resize(static_cast<size_t>(L * B * 3 * S * S));
  batch.actions.resize(static_cast<size_t>(L * B * o.action_dim));
  batch.rewards.resize(static_cast<size_t>(L * B));
  for (auto& a : batch.actions) a = static_cast<float>(data_rng.uniform(-1.0, 1.0));
  for (auto& r : batch.rewards) r = static_cast<float>(data_rng.uniform());

  nn::Tape tape;
  tape.set_release_grads(o.release_grads);
  std::vector<float> start_features(static_cast<size_t>(L * B * sizes.x_feature()));
  // Posterior x features of every (t, b), detached: the policy's start states.
  auto copy_start_features = [&](const model::ObserveResult& r) {
    float* dst = start_features.data();
    for (const auto& post : r.posteriors)
      for (int64_t b = 0; b < B; ++b) {
        dst = std::copy_n(post.hx.data() + b * sizes.x_belief, sizes.x_belief, dst);
        dst = std::copy_n(post.sx.data() + b * sizes.x_state, sizes.x_state, dst);
      }
  };
  auto model_update = [&] {
    model::frames_to_model_input(frames.data(), L * B, S, batch.images.data());
    copy_start_features(nets.model_step(tape, batch, noise_rng, clip));
  };
  auto policy_update = [&] { nets.policy.update(tape, start_features, L * B, noise_rng); };

  auto emit = [&](const char* name, const Timing& t) {
    return on_row(TrainBenchRow{name, B, L, o.threads, o.repeats, t.median, t.min, peak_rss_mb(), t.flops, peak});
  };
  if (o.model_update) {
    if (!emit("model_update", time_runs(o.repeats, model_update))) return false;
  } else if (o.policy_update) {
    // Start states from a forward pass only, on a tape that is freed before the policy row; the peak of
    // that pass is not the policy's, so VmHWM restarts after it (PyTorch takes them under no_grad).
    model::frames_to_model_input(frames.data(), L * B, S, batch.images.data());
    {
      nn::Tape forward_tape;
      copy_start_features(nets.model.observe(forward_tape, batch, noise_rng));
    }
    reset_peak_rss();
  }
  if (o.policy_update && !emit("policy_update", time_runs(o.repeats, policy_update))) return false;
  return true;
}

}  // namespace dn::train
