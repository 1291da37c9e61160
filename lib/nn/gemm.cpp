#include "nn/gemm.h"

#include <Eigen/Core>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.h"
#include "nn/flops.h"

#ifdef DENOISE_HAVE_ONEDNN
#include <oneapi/dnnl/dnnl.h>
// Exported by libdnnl (C linkage, row-major like dnnl_sgemm) but declared only in oneDNN's own tests'
// headers: bf16 A and B (raw bits), fp32 accumulation and C.
extern "C" dnnl_status_t dnnl_gemm_bf16bf16f32(char transa, char transb, dnnl_dim_t M, dnnl_dim_t N, dnnl_dim_t K,
                                                float alpha, const uint16_t* A, dnnl_dim_t lda, const uint16_t* B,
                                                dnnl_dim_t ldb, float beta, float* C, dnnl_dim_t ldc);
#endif

namespace dn::nn {

namespace {

thread_local Precision current_precision = Precision::fp32;

#ifdef DENOISE_HAVE_ONEDNN
// rows x cols of src (row stride ld) into a dense bf16 matrix in a per-thread buffer (slot 0: A, 1: B).
const uint16_t* to_bf16_matrix(int slot, const float* src, int64_t rows, int64_t cols, int64_t ld) {
  thread_local std::vector<uint16_t> buffers[2];
  std::vector<uint16_t>& out = buffers[slot];
  if (out.size() < static_cast<size_t>(rows * cols)) out.resize(static_cast<size_t>(rows * cols));
  for (int64_t r = 0; r < rows; ++r) {
    const float* s = src + r * ld;
    uint16_t* d = out.data() + r * cols;
    for (int64_t j = 0; j < cols; ++j) d[j] = to_bf16(s[j]);
  }
  return out.data();
}
#endif

#ifndef DENOISE_HAVE_ONEDNN
using MatR = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Strided = Eigen::OuterStride<>;
using CMapS = Eigen::Map<const MatR, 0, Strided>;
using MapS = Eigen::Map<MatR, 0, Strided>;

void eigen_gemm(bool ta, bool tb, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda,
                const float* b, int64_t ldb, float beta, float* c, int64_t ldc) {
  MapS C(c, m, n, Strided(ldc));
  if (beta == 0.0f)
    C.setZero();
  else if (beta != 1.0f)
    C *= beta;
  const CMapS A(a, ta ? k : m, ta ? m : k, Strided(lda)), B(b, tb ? n : k, tb ? k : n, Strided(ldb));
  if (!ta && !tb) C.noalias() += alpha * A * B;
  if (!ta && tb) C.noalias() += alpha * A * B.transpose();
  if (ta && !tb) C.noalias() += alpha * A.transpose() * B;
  if (ta && tb) C.noalias() += alpha * A.transpose() * B.transpose();
}
#endif

}  // namespace

void gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, float alpha, const float* a, int64_t lda,
          const float* b, int64_t ldb, float beta, float* c, int64_t ldc) {
  if (m <= 0 || n <= 0) return;
  add_gemm_flops(m, n, k);
  if (k <= 0) {  // an empty sum: C = beta * C
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) c[i * ldc + j] = beta == 0.0f ? 0.0f : beta * c[i * ldc + j];
    return;
  }
#ifdef DENOISE_HAVE_ONEDNN
  if (current_precision == Precision::bf16) {
    // op(A) is m x k: stored k x m when transposed; op(B) is k x n: stored n x k when transposed.
    const int64_t a_rows = trans_a ? k : m, a_cols = trans_a ? m : k, b_rows = trans_b ? n : k, b_cols = trans_b ? k : n;
    const uint16_t* a16 = to_bf16_matrix(0, a, a_rows, a_cols, lda);
    const uint16_t* b16 = to_bf16_matrix(1, b, b_rows, b_cols, ldb);
    const dnnl_status_t s = dnnl_gemm_bf16bf16f32(trans_a ? 'T' : 'N', trans_b ? 'T' : 'N', m, n, k, alpha, a16, a_cols,
                                                  b16, b_cols, beta, c, ldc);
    if (s != dnnl_success)
      fail(DN_EINVAL, "gemm: oneDNN's bf16 product failed with status " + std::to_string(static_cast<int>(s)) +
                          " (does this CPU support bf16? use nn.precision=fp32)");
    return;
  }
  const dnnl_status_t s = dnnl_sgemm(trans_a ? 'T' : 'N', trans_b ? 'T' : 'N', m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  if (s != dnnl_success) fail(DN_ENOMEM, "gemm: oneDNN sgemm failed with status " + std::to_string(static_cast<int>(s)));
#else
  eigen_gemm(trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
#endif
}

uint16_t to_bf16(float v) {
  uint32_t u;
  std::memcpy(&u, &v, sizeof u);
  if ((u & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((u >> 16) | 0x40u);  // NaN stays quiet NaN
  u += 0x7fffu + ((u >> 16) & 1u);
  return static_cast<uint16_t>(u >> 16);
}

float from_bf16(uint16_t v) {
  const uint32_t u = static_cast<uint32_t>(v) << 16;
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

Precision gemm_precision() { return current_precision; }

bool gemm_supports_bf16() {
#ifdef DENOISE_HAVE_ONEDNN
  // oneDNN runs bf16 products on CPUs with AVX-512 (natively with avx512_bf16) and reports
  // "unimplemented" elsewhere: ask it once with a 1 x 1 product.
  static const bool supported = [] {
    const uint16_t one = to_bf16(1.0f);
    float c = 0.0f;
    return dnnl_gemm_bf16bf16f32('N', 'N', 1, 1, 1, 1.0f, &one, 1, &one, 1, 0.0f, &c, 1) == dnnl_success && c == 1.0f;
  }();
  return supported;
#else
  return false;
#endif
}

Precision parse_precision(const char* name) {
  const std::string s = name ? name : "";
  if (s == "fp32") return Precision::fp32;
  if (s == "bf16") return Precision::bf16;
  fail(DN_EINVAL, "unknown precision '" + s + "' (fp32 or bf16)");
}

PrecisionScope::PrecisionScope(Precision p) : saved_(current_precision) {
  if (p == Precision::bf16 && !gemm_supports_bf16())
    fail(DN_EINVAL, std::string("nn.precision=bf16 is not available here: ") +
                        (std::strcmp(gemm_backend(), "onednn") == 0 ? "oneDNN has no bf16 product for this CPU (it needs AVX-512)"
                                                                     : "this build multiplies with Eigen (bf16 needs oneDNN, libdnnl-dev)") +
                        "; use nn.precision=fp32");
  current_precision = p;
}

PrecisionScope::~PrecisionScope() { current_precision = saved_; }

const char* gemm_backend() {
#ifdef DENOISE_HAVE_ONEDNN
  return "onednn";
#else
  return "eigen";
#endif
}

}  // namespace dn::nn
