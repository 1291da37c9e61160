// Counted floating-point work of matrix products, for the benchmarks' roofline (`denoise bench`).
// nn::gemm, which every op's product goes through (dense layers, matmul, the GRU's gates, the GEMM inside
// each convolution; forward and backward), adds 2*m*n*k (one multiply and one add per term) per call. Elementwise work, im2col/col2im and reductions are not counted: they are memory-bound, and
// the yardstick these FLOPs are held against is the machine's GEMM peak.
#pragma once

#include <cstdint>

namespace dn::nn {

// Relaxed atomic add: one per product (per op call), not per element, so it costs nothing measurable.
void add_gemm_flops(int64_t m, int64_t n, int64_t k);
// FLOPs counted since the process started.
double gemm_flops();

}  // namespace dn::nn
