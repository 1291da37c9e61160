// Normalisation: LayerNorm over axis 1 (channel_norm), fused into one node.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/error.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace dn::nn {

namespace {

// ints: N, C, inner (the product of the axes after 1). saved: x_hat [N, C, inner], then 1/sigma [N, inner].
// With gh = g * gain: dx = (gh - mean_c(gh) - x_hat * mean_c(gh * x_hat)) / sigma; dgain = sum g x_hat;
// dbias = sum g.
void channel_norm_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ix = t.input(n, 0), igain = t.input(n, 1), ibias = t.input(n, 2);
  const int64_t N = n.ints[0], C = n.ints[1], inner = n.ints[2];
  const float* g = n.grad;
  const float* xhat = n.saved;
  const float* rstd = n.saved + N * C * inner;
  const float* gain = t.node(igain).value;
  float *gx = t.grad_of(ix), *ggain = t.grad_of(igain), *gbias = t.grad_of(ibias);
  if (ggain || gbias) {
    // Per channel in a fixed order: the sums do not depend on threads.
#pragma omp parallel for schedule(static) if (N * C * inner >= kParallelGrain)
    for (int64_t c = 0; c < C; ++c) {
      // Float sums over one plane (vectorised), added up in double across the batch.
      double sg = 0.0, sgx = 0.0;
      for (int64_t b = 0; b < N; ++b) {
        const float* gp = g + (b * C + c) * inner;
        const float* hp = xhat + (b * C + c) * inner;
        float pg = 0.0f, pgx = 0.0f;
#pragma omp simd reduction(+ : pg, pgx)
        for (int64_t p = 0; p < inner; ++p) pg += gp[p], pgx += gp[p] * hp[p];
        sg += pg;
        sgx += pgx;
      }
      if (ggain) ggain[c] += static_cast<float>(sgx);
      if (gbias) gbias[c] += static_cast<float>(sg);
    }
  }
  if (!gx) return;
  const float inv_c = 1.0f / static_cast<float>(C);
#pragma omp parallel if (N * C * inner >= kParallelGrain)
  {
    std::vector<float> m1(static_cast<size_t>(inner)), m2(static_cast<size_t>(inner));
#pragma omp for schedule(static)
    for (int64_t b = 0; b < N; ++b) {
      std::fill(m1.begin(), m1.end(), 0.0f);
      std::fill(m2.begin(), m2.end(), 0.0f);
      for (int64_t c = 0; c < C; ++c) {
        const float* gp = g + (b * C + c) * inner;
        const float* hp = xhat + (b * C + c) * inner;
        for (int64_t p = 0; p < inner; ++p) {
          const float gh = gp[p] * gain[c];
          m1[p] += gh, m2[p] += gh * hp[p];
        }
      }
      const float* rs = rstd + b * inner;
      for (int64_t c = 0; c < C; ++c) {
        const float* gp = g + (b * C + c) * inner;
        const float* hp = xhat + (b * C + c) * inner;
        float* dx = gx + (b * C + c) * inner;
        for (int64_t p = 0; p < inner; ++p)
          dx[p] += rs[p] * (gp[p] * gain[c] - m1[p] * inv_c - hp[p] * m2[p] * inv_c);
      }
    }
  }
}

}  // namespace

Var channel_norm(Var x, Var gain, Var bias, float eps) {
  check_same_tape(x, gain, "channel_norm");
  check_same_tape(x, bias, "channel_norm");
  const Shape xs = x.shape();
  if (xs.rank() < 2) fail(DN_EINVAL, "channel_norm: input " + xs.str() + " needs a channel axis 1");
  const int64_t N = xs[0], C = xs[1], inner = xs.numel() / std::max<int64_t>(N * C, 1);
  if (gain.shape() != Shape{C} || bias.shape() != Shape{C})
    fail(DN_EINVAL, "channel_norm: gain " + gain.shape().str() + " and bias " + bias.shape().str() + " must be [" +
                        std::to_string(C) + "] for input " + xs.str());
  const Var y = x.tape->record(xs, &channel_norm_backward, {x, gain, bias});
  Node& n = x.tape->node(y.id);
  n.ints = {N, C, inner, 0};
  n.floats[0] = eps;
  n.saved = x.tape->alloc(N * C * inner + N * inner);
  float* xhat = n.saved;
  float* rstd = n.saved + N * C * inner;
  float* out = n.value;
  const float *xv = x.data(), *gv = gain.data(), *bv = bias.data();
  const float inv_c = 1.0f / static_cast<float>(C);
#pragma omp parallel if (N * C * inner >= kParallelGrain)
  {
    std::vector<float> mu(static_cast<size_t>(inner)), var(static_cast<size_t>(inner));
#pragma omp for schedule(static)
    for (int64_t b = 0; b < N; ++b) {
      std::fill(mu.begin(), mu.end(), 0.0f);
      std::fill(var.begin(), var.end(), 0.0f);
      for (int64_t c = 0; c < C; ++c) {
        const float* xp = xv + (b * C + c) * inner;
        for (int64_t p = 0; p < inner; ++p) mu[p] += xp[p];
      }
      for (int64_t p = 0; p < inner; ++p) mu[p] *= inv_c;
      for (int64_t c = 0; c < C; ++c) {
        const float* xp = xv + (b * C + c) * inner;
        for (int64_t p = 0; p < inner; ++p) {
          const float d = xp[p] - mu[p];
          var[p] += d * d;
        }
      }
      float* rs = rstd + b * inner;
      for (int64_t p = 0; p < inner; ++p) rs[p] = 1.0f / std::sqrt(var[p] * inv_c + eps);
      for (int64_t c = 0; c < C; ++c) {
        const float* xp = xv + (b * C + c) * inner;
        float* hp = xhat + (b * C + c) * inner;
        float* yp = out + (b * C + c) * inner;
        for (int64_t p = 0; p < inner; ++p) {
          hp[p] = (xp[p] - mu[p]) * rs[p];
          yp[p] = hp[p] * gv[c] + bv[c];
        }
      }
    }
  }
  return y;
}

}  // namespace dn::nn
