#include "nn/flops.h"

#include <atomic>

namespace dn::nn {
namespace {
std::atomic<uint64_t> counted{0};
}  // namespace

void add_gemm_flops(int64_t m, int64_t n, int64_t k) {
  counted.fetch_add(2 * static_cast<uint64_t>(m) * static_cast<uint64_t>(n) * static_cast<uint64_t>(k),
                    std::memory_order_relaxed);
}

double gemm_flops() { return static_cast<double>(counted.load(std::memory_order_relaxed)); }

}  // namespace dn::nn
