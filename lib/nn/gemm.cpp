#include "nn/gemm.h"

#include <Eigen/Core>
#include <string>

#include "core/error.h"
#include "nn/flops.h"

#ifdef DENOISE_HAVE_ONEDNN
#include <oneapi/dnnl/dnnl.h>
#endif

namespace dn::nn {

namespace {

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
  const ProductSignalHold hold;
  const dnnl_status_t s = dnnl_sgemm(trans_a ? 'T' : 'N', trans_b ? 'T' : 'N', m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
  if (s != dnnl_success) fail(DN_ENOMEM, "gemm: oneDNN sgemm failed with status " + std::to_string(static_cast<int>(s)));
#else
  eigen_gemm(trans_a, trans_b, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
#endif
}

ProductSignalHold::ProductSignalHold() noexcept {
#ifdef DENOISE_HAVE_ONEDNN
  // No signal handler may run inside oneDNN's kernels (nn/signal_hold.h says why).
  hold_in_workers();
  hold_.emplace();
#endif
}

const char* gemm_backend() {
#ifdef DENOISE_HAVE_ONEDNN
  return "onednn";
#else
  return "eigen";
#endif
}

}  // namespace dn::nn
