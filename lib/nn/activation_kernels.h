// Vectorised activation kernels shared by the elementwise ops and the layers that fuse them, so a fused
// and an unfused layer give the same bits.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>

#include "nn/threads.h"

namespace dn::nn {

// The kernels run over fixed blocks of the array (Eigen's vectorised loop treats a block's unaligned head
// and its tail element by element, with scalar functions: the blocks fix which elements those are).
inline constexpr int64_t kActivationBlock = int64_t{1} << 14;

// Applies `kernel` to `v` in fixed blocks (threaded for long arrays; the split does not change any value).
template <class Kernel>
void for_blocks(float* v, int64_t count, Kernel kernel) {
  constexpr int64_t kBlock = kActivationBlock;
  const int64_t blocks = (count + kBlock - 1) / kBlock;
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
  for (int64_t b = 0; b < blocks; ++b) {
    Eigen::Map<Eigen::ArrayXf> x(v + b * kBlock, std::min(kBlock, count - b * kBlock));
    kernel(x);
  }
}

// ELU in place: x for x > 0, alpha (e^x - 1) otherwise. Computed as max(x, 0) + alpha (exp(min(x, 0)) - 1)
// with Eigen's vectorised exp rather than libm's scalar expm1, which took as long as all the GEMMs of a
// quick training run: 15x faster, exact for x > 0, within 6e-8 absolute of expm1 below (the relative
// accuracy of expm1 near 0 is lost, which an activation does not need). elu_block is one block's kernel.
inline void elu_block(Eigen::Map<Eigen::ArrayXf>& x, float alpha) { x = x.max(0.0f) + alpha * (x.min(0.0f).exp() - 1.0f); }
inline void elu_inplace(float* v, int64_t count, float alpha = 1.0f) {
  for_blocks(v, count, [alpha](Eigen::Map<Eigen::ArrayXf>& x) { elu_block(x, alpha); });
}

// tanh and the logistic sigmoid in place, with Eigen's vectorised tanh and exp (a few ulp from libm's).
inline void tanh_inplace(float* v, int64_t count) {
  for_blocks(v, count, [](Eigen::Map<Eigen::ArrayXf>& x) { x = x.tanh(); });
}
inline void sigmoid_inplace(float* v, int64_t count) {
  for_blocks(v, count, [](Eigen::Map<Eigen::ArrayXf>& x) { x = 1.0f / (1.0f + (-x).exp()); });
}

// softplus in place, log(1 + e^x) (x itself above 20, as torch's threshold), as max(x, 0) + log(1 + e^-|x|)
// with Eigen's vectorised exp and log (its log1p calls libm's scalar log1pf, which was the largest single
// entry of the quick policy update outside the GEMMs). Absolute error below 1e-7: where e^-|x| vanishes
// against 1 the term it drops is under 6e-8.
inline void softplus_inplace(float* v, int64_t count) {
  for_blocks(v, count, [](Eigen::Map<Eigen::ArrayXf>& x) {
    x = (x > 20.0f).select(x, x.max(0.0f) + (1.0f + (-x.abs()).exp()).log());
  });
}

}  // namespace dn::nn
