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

// The precision of gemm's multiplications. bf16 rounds A and B to bfloat16 (round to nearest even) and
// multiplies them with fp32 accumulation and an fp32 C (oneDNN's gemm_bf16bf16f32; avx512_bf16 where the
// CPU has it); C, alpha, beta and everything outside gemm stay fp32. Per thread: an op that runs gemm on
// OpenMP workers hands its caller's precision to them (PrecisionScope inside the parallel region).
enum class Precision { fp32, bf16 };
Precision gemm_precision();
// True when this build and CPU can run bf16 products (oneDNN was found and runs bf16 here: AVX-512).
bool gemm_supports_bf16();
// "fp32" or "bf16" (the config's spelling); fails with DN_EINVAL on any other name.
Precision parse_precision(const char* name);

// Sets the calling thread's gemm precision for its scope and restores the previous one after. bf16 where
// gemm_supports_bf16() is false fails with DN_EINVAL.
class PrecisionScope {
 public:
  explicit PrecisionScope(Precision p);
  ~PrecisionScope();
  PrecisionScope(const PrecisionScope&) = delete;
  PrecisionScope& operator=(const PrecisionScope&) = delete;

 private:
  Precision saved_;
};

// fp32 -> bf16 bits, round to nearest even (NaN stays a quiet NaN); exposed for tests.
uint16_t to_bf16(float v);
float from_bf16(uint16_t v);

}  // namespace dn::nn
