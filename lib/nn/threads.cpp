#include "nn/threads.h"

#include <string>

#include "core/error.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dn::nn {

void set_num_threads(int threads) {
  if (threads < 1) fail(DN_EINVAL, "thread count must be at least 1, got " + std::to_string(threads));
  // Eigen follows OpenMP's thread count of the calling thread as long as nobody calls
  // Eigen::setNbThreads (its default), so GemmThreads can lower it for one product without touching
  // other threads. setNbThreads itself writes a process-global: called from every eval worker, as it
  // once was here, that was a data race (found by the tsan preset).
#ifdef _OPENMP
  omp_set_num_threads(threads);
#endif
}

GemmThreads::GemmThreads(int64_t m, int64_t n, int64_t k) {
#ifdef _OPENMP
  if (static_cast<double>(m) * static_cast<double>(n) * static_cast<double>(k) < kParallelGemmWork) {
    const int current = omp_get_max_threads();
    if (current > 1) {
      saved_ = current;
      omp_set_num_threads(1);
    }
  }
#else
  (void)m, (void)n, (void)k;
#endif
}

GemmThreads::~GemmThreads() {
#ifdef _OPENMP
  if (saved_ > 0) omp_set_num_threads(saved_);
#endif
}

int num_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

}  // namespace dn::nn
