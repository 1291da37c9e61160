// Benchmark of one training iteration (`denoise bench train`; library dn_bench, namespace dn::bench, on
// top of dn_train): a world-model update (observe, backward, clip, Adam) and a policy update (imagination
// from every posterior x state, actor and value Adam steps), exactly as Trainer::train_round runs them, on
// synthetic uint8 batches; and this process's peak resident set (/proc/self/status).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace dn::bench {

struct TrainBenchOptions {
  std::string preset = "paper";
  std::string model;     // "" keeps the preset's; "denoised" or "dreamer"
  int64_t batch = 0;     // <= 0: the preset's train.batch_size
  int64_t chunk = 0;     // <= 0: the preset's train.chunk_length
  int64_t action_dim = 6;
  int threads = 2;
  int repeats = 3;
  bool model_update = true, policy_update = true;
  uint64_t seed = 0;
  bool release_grads = true;  // nn::Tape::set_release_grads on the update tape
  std::vector<std::string> settings;  // "key=value" config settings applied after batch and chunk
};

struct TrainBenchRow {
  std::string name;  // "model_update" or "policy_update"
  int64_t batch = 0, chunk = 0;
  int threads = 0, repeats = 0;
  double ms = 0, ms_min = 0;  // median and fastest of `repeats` runs after one warm-up
  double peak_rss_mb = 0;     // this process's VmHWM after the row (MiB); 0 if unavailable. A policy row
                              // run alone excludes the forward pass that makes its start states.
  double flops = 0;           // FLOPs of one update: its matrix products, counted from their shapes (nn/flops.h)
  double peak_gflops = 0;     // the GEMM peak at `threads`, measured before the rows (nn::measure_gemm_peak_gflops)
};

// Runs the rows in order and hands each to on_row; stops early when on_row returns false.
// Returns false if stopped.
bool run_train_benchmarks(const TrainBenchOptions& options, const std::function<bool(const TrainBenchRow&)>& on_row);

// The input of the PyTorch reference (bench/torch/denoise_torch.py): the configuration's networks before
// one model update and one policy update, the synthetic batch and the policy's start states, the
// parameters after both updates, and as metadata the resolved config (TOML), the noise stream's seed and
// our loss terms and gradient norms. Runs the two updates exactly as run_train_benchmarks times them.
void write_torch_case(const TrainBenchOptions& options, const std::string& path);

// Peak resident set (VmHWM) of this process in MiB, or 0 when /proc is not available.
double peak_rss_mb();
// Restart VmHWM at the current resident set (Linux clear_refs); false if not possible.
bool reset_peak_rss();

}  // namespace dn::bench
