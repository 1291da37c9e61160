// One matrix product for every op: C = alpha * op(A) * op(B) + beta * C, all row-major, op = transpose
// when the flag is set (A is M x K after op, B is K x N, C is M x N; lda, ldb, ldc are row strides).
// Runs oneDNN's sgemm where the build found it (DENOISE_HAVE_ONEDNN: 0.24-0.71x Eigen's time on the quick
// update's products, `bench/nn/bf16_gemm --quick`, measured under load), else Eigen. Threads: the calling thread's OpenMP count, as
// GemmThreads sets it; inside a parallel region, one thread. Deterministic for a fixed thread count.
// Every call adds its 2*m*n*k to the FLOP count of nn/flops.h.
#pragma once

#include <cstdint>
#include <optional>

#include "nn/signal_hold.h"

namespace dn::nn {

void gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda,
          const float* b, int64_t ldb, float beta, float* c, int64_t ldc);

// Where gemm runs oneDNN, holds the asynchronous signals in the calling thread and its OpenMP workers
// for the scope (nn/signal_hold.h says why); else nothing. gemm holds them itself; a loop of many
// products (a parallel region of conv chunks) opens one of these around the region so that its
// products hold for free.
class ProductSignalHold {
 public:
  ProductSignalHold() noexcept;

 private:
  std::optional<SignalHold> hold_;
};

// "onednn" or "eigen": what gemm runs on (for benchmarks and reports).
const char* gemm_backend();

}  // namespace dn::nn
