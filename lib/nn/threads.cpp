#include "nn/threads.h"

#include <Eigen/Core>
#include <string>

#include "core/error.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dn::nn {

void set_num_threads(int threads) {
  if (threads < 1) fail(DN_EINVAL, "thread count must be at least 1, got " + std::to_string(threads));
  Eigen::setNbThreads(threads);
#ifdef _OPENMP
  omp_set_num_threads(threads);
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
