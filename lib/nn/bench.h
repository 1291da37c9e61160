// Benchmarks of the engine (`denoise bench nn`): the 64x64 conv encoder+decoder of algorithm.md §1.5-1.6,
// the RSSM-like GRU/MLP stack, and a plain matmul through the ops' GEMM (nn::gemm).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace dn::nn {

struct BenchRow {
  std::string name;
  int64_t frames = 0;
  int threads = 0;
  double ms = 0.0;      // median over repeats, after one warm-up run
  double gflops = 0.0;  // analytic FLOPs / median time
  int repeats = 0;      // timed runs behind the median
  double ms_min = 0.0;  // fastest timed run
  double flops = 0.0;   // FLOPs of one run: its matrix products, counted from their shapes (nn/flops.h)
  double peak_gflops = 0.0;  // the GEMM peak at `threads`, measured before the rows of the same call
};

// Median and fastest milliseconds of `repeats` runs of `run` after two warm-ups, and the FLOPs the first
// counted (nn/flops.h; every run does the same products). Two, because the first run grows the tape's
// arenas in pieces (and oneDNN JITs its kernels) and the second first-touches the merged blocks: at the
// paper's 50 x 50 the second model update took 8.1 s and the steady state 3.1-3.5 s (2 idle threads).
// Training runs thousands of updates, so the steady state is what a row reports.
struct Timing {
  double median = 0, min = 0;
  int repeats = 0;
  double flops = 0;
};
Timing time_runs(int repeats, const std::function<void()>& run);

// This machine's fp32 GEMM peak on `threads` threads: the best GFLOP/s of square products through
// nn::gemm, the GEMM the ops run (oneDNN's sgemm, or Eigen's without it; n = 1024 and 2048, the fastest
// of `repeats` runs each, after a warm-up). The yardstick of the
// roofline columns; measure it in the same process as the rows it is held against.
double measure_gemm_peak_gflops(int threads, int repeats = 3);
// /proc/cpuinfo's "model name" (the first CPU), or "" where unavailable.
std::string cpu_model();

struct BenchOptions {
  int threads = 2;
  int repeats = 5;
  std::vector<int64_t> encoder_decoder_frames = {2500, 512};
  int64_t sequence_batch = 50;   // GRU/MLP stack: batch x length
  int64_t sequence_length = 50;
  bool encoder_decoder = true, gru_mlp = true, matmul = true;  // which rows to run
};

// Row names: "encoder_decoder_fwd_bwd" (one per frame count), "gru_mlp_fwd_bwd", "matmul_1024".
std::vector<BenchRow> run_nn_benchmarks(const BenchOptions& options);
// The same, handing each row to on_row as soon as it is measured; stops when on_row returns false.
// Returns false if stopped.
bool run_nn_benchmarks(const BenchOptions& options, const std::function<bool(const BenchRow&)>& on_row);
// {"name": ..., "frames": ..., "threads": ..., "ms": ..., "gflops": ...}
std::string bench_row_json(const BenchRow& row);

}  // namespace dn::nn
