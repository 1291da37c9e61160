// One matrix product for every op: C = alpha * op(A) * op(B) + beta * C, all row-major, op = transpose
// when the flag is set (A is M x K after op, B is K x N, C is M x N; lda, ldb, ldc are row strides).
// Runs oneDNN's sgemm where the build found it (DENOISE_HAVE_ONEDNN: 0.24-0.71x Eigen's time on the quick
// update's products, `bench/nn/bf16_gemm --quick`, measured under load), else Eigen. Threads: the calling thread's OpenMP count, as
// GemmThreads sets it; inside a parallel region, one thread. Deterministic for a fixed thread count.
// Every call adds its 2*m*n*k to the FLOP count of nn/flops.h.
#pragma once

#include <cstdint>

namespace dn::nn {

void gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda,
          const float* b, int64_t ldb, float beta, float* c, int64_t ldc);

// "onednn" or "eigen": what gemm runs on (for benchmarks and reports).
const char* gemm_backend();

}  // namespace dn::nn
