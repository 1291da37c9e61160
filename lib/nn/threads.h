// Thread count for Eigen products and OpenMP loops. For a fixed count every op is bitwise reproducible:
// work is split by static schedules and partial sums are combined in thread order.
#pragma once

#include <cstdint>

namespace dn::nn {

void set_num_threads(int threads);
int num_threads();

// Elementwise loops shorter than this run on one thread: the fork costs more than it saves (and on a
// loaded machine a fork waits for every worker to be scheduled, which can take milliseconds).
inline constexpr int64_t kParallelGrain = int64_t{1} << 18;

// Matrix products with fewer multiply-adds than this run on one thread (Eigen's own cut-off, 50k per
// thread, forks for products of microseconds, whose threads then spin on each other's packed blocks).
// 2^24 (16.8M): on an idle machine the quick latent SAC update at 50 x 50 (products of 2450 x 100 x 100
// and x 146, 24.5M-36M) takes 26 ms with them split over 2 threads against 31 ms unsplit (0.50x against
// 0.575x torch); on a loaded one they were 2-4x slower split, so 2^26 wins there (README, Performance,
// "SAC updates"). The product counts are the idle machine's.
inline constexpr double kParallelGemmWork = double(int64_t{1} << 24);

// Runs the Eigen products in its scope on one thread when m * n * k < kParallelGemmWork. The choice
// depends only on the shape, so results stay bitwise reproducible for a fixed thread count. Affects
// only the calling thread (OpenMP's per-thread thread count, which Eigen reads).
class GemmThreads {
 public:
  GemmThreads(int64_t m, int64_t n, int64_t k);
  ~GemmThreads();
  GemmThreads(const GemmThreads&) = delete;
  GemmThreads& operator=(const GemmThreads&) = delete;

 private:
  int saved_ = 0;  // thread count to restore, 0 if unchanged
};

}  // namespace dn::nn
