// Thread count for Eigen products and OpenMP loops. For a fixed count every op is bitwise reproducible:
// work is split by static schedules and partial sums are combined in thread order.
#pragma once

#include <cstdint>

namespace dn::nn {

void set_num_threads(int threads);
int num_threads();

// Elementwise loops shorter than this run on one thread: the fork costs more than it saves.
inline constexpr int64_t kParallelGrain = int64_t{1} << 15;

}  // namespace dn::nn
