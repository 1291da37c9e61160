// Normalisation, each fused into one node: LayerNorm over axis 1 (channel_norm), filter response
// normalisation with its TLU (filter_response_norm) and BatchNorm in training mode (batch_norm).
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


// ---- filter response normalisation + TLU ----
// ints: N, C, P (= H * W). saved: d = sqrt(nu^2 + eps) per plane [N, C]. The input x (the conv's output,
// stored by its own node) and d give x_hat = x / d and y = gamma x_hat + beta again, bit for bit, so the
// node stores nothing else. Per plane, with gy = g where y >= tau (maximum's ties go to y) and
// S = sum gy x_hat: dx = (gamma gy - x_hat gamma S / P) / d; dgamma = S, dbeta = sum gy, dtau = sum of g
// where y < tau.
void frn_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ix = t.input(n, 0), ig = t.input(n, 1), ib = t.input(n, 2), it = t.input(n, 3);
  const int64_t N = n.ints[0], C = n.ints[1], P = n.ints[2];
  const float* x = t.node(ix).value;
  const float *gamma = t.node(ig).value, *beta = t.node(ib).value, *tau = t.node(it).value;
  const float* d = n.saved;
  const float* g = n.grad;
  bool fresh = false;
  float* gx = t.grad_of(ix, &fresh);
  float *ggamma = t.grad_of(ig), *gbeta = t.grad_of(ib), *gtau = t.grad_of(it);
  const bool params = ggamma || gbeta || gtau;
  // per-plane sums (S, sum gy, sum of the cut g), combined per channel in batch order below
  double* part = params ? reinterpret_cast<double*>(t.scratch(2 * 3 * N * C, false)) : nullptr;
#pragma omp parallel for schedule(static) if (N * C * P >= kParallelGrain)
  for (int64_t plane = 0; plane < N * C; ++plane) {
    const int64_t c = plane % C;
    const float* xp = x + plane * P;
    const float* gp = g + plane * P;
    const float dp = d[plane], ga = gamma[c], be = beta[c], ta = tau[c];
    // vectorised float sums (lane partials of P / 8 terms); their order depends on the build only, never
    // on the threads
    float s = 0.0f, sb = 0.0f, st = 0.0f;
#pragma omp simd reduction(+ : s, sb, st)
    for (int64_t i = 0; i < P; ++i) {
      const float xh = xp[i] / dp;
      const float y = xh * ga + be;
      const float gy = y >= ta ? gp[i] : 0.0f;
      s += gy * xh;
      sb += gy;
      st += gp[i] - gy;
    }
    if (part) {
      part[plane * 3] = s;
      part[plane * 3 + 1] = sb;
      part[plane * 3 + 2] = st;
    }
    if (!gx) continue;
    const float k = ga * (s / static_cast<float>(P));
    float* dx = gx + plane * P;
    for (int64_t i = 0; i < P; ++i) {
      const float xh = xp[i] / dp;
      const float y = xh * ga + be;
      const float gy = y >= ta ? gp[i] : 0.0f;
      const float v = (ga * gy - xh * k) / dp;
      dx[i] = fresh ? v : dx[i] + v;
    }
  }
  if (!params) return;
  for (int64_t c = 0; c < C; ++c) {
    double s = 0.0, sb = 0.0, st = 0.0;
    for (int64_t b = 0; b < N; ++b) {
      const double* q = part + (b * C + c) * 3;
      s += q[0], sb += q[1], st += q[2];
    }
    if (ggamma) ggamma[c] += static_cast<float>(s);
    if (gbeta) gbeta[c] += static_cast<float>(sb);
    if (gtau) gtau[c] += static_cast<float>(st);
  }
}

// ---- BatchNorm (training mode) over the rows of [N, C] ----
// saved: x_hat [N, C], then 1 / sqrt(var + eps) [C]. With gh = g gamma:
// dx = (gh - mean_n(gh) - x_hat mean_n(gh x_hat)) / sqrt(var + eps); dgamma = sum g x_hat; dbeta = sum g.
void batch_norm_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ix = t.input(n, 0), ig = t.input(n, 1), ib = t.input(n, 2);
  const int64_t N = n.ints[0], C = n.ints[1];
  const float* xhat = n.saved;
  const float* rstd = n.saved + N * C;
  const float* gamma = t.node(ig).value;
  const float* g = n.grad;
  float *gx = t.grad_of(ix), *ggamma = t.grad_of(ig), *gbeta = t.grad_of(ib);
  for (int64_t c = 0; c < C; ++c) {
    double sg = 0.0, sgx = 0.0;
    for (int64_t b = 0; b < N; ++b) {
      sg += g[b * C + c];
      sgx += static_cast<double>(g[b * C + c]) * xhat[b * C + c];
    }
    if (ggamma) ggamma[c] += static_cast<float>(sgx);
    if (gbeta) gbeta[c] += static_cast<float>(sg);
    if (!gx) continue;
    const float m1 = static_cast<float>(sg / static_cast<double>(N)) * gamma[c];
    const float m2 = static_cast<float>(sgx / static_cast<double>(N)) * gamma[c];
    for (int64_t b = 0; b < N; ++b) gx[b * C + c] += rstd[c] * (g[b * C + c] * gamma[c] - m1 - xhat[b * C + c] * m2);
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

Var filter_response_norm(Var x, Var gamma, Var beta, Var tau, float eps) {
  check_same_tape(x, gamma, "filter_response_norm");
  check_same_tape(x, beta, "filter_response_norm");
  check_same_tape(x, tau, "filter_response_norm");
  const Shape xs = x.shape();
  if (xs.rank() != 4) fail(DN_EINVAL, "filter_response_norm: input " + xs.str() + " is not [N, C, H, W]");
  const int64_t N = xs[0], C = xs[1], P = xs[2] * xs[3];
  for (const Var& v : {gamma, beta, tau})
    if (v.shape() != Shape{C})
      fail(DN_EINVAL, "filter_response_norm: parameter " + v.shape().str() + " for input " + xs.str());
  const Var y = x.tape->record(xs, &frn_backward, {x, gamma, beta, tau});
  Node& n = x.tape->node(y.id);
  n.ints = {N, C, P, 0};
  n.floats[0] = eps;
  n.saved = x.tape->alloc(N * C);
  float* d = n.saved;
  float* out = n.value;
  const float *xv = x.data(), *gv = gamma.data(), *bv = beta.data(), *tv = tau.data();
#pragma omp parallel for schedule(static) if (N * C * P >= kParallelGrain)
  for (int64_t plane = 0; plane < N * C; ++plane) {
    const int64_t c = plane % C;
    const float* xp = xv + plane * P;
    double s = 0.0;
#pragma omp simd reduction(+ : s)
    for (int64_t i = 0; i < P; ++i) s += static_cast<double>(xp[i]) * xp[i];
    const float nu2 = static_cast<float>(s / static_cast<double>(P));
    const float dp = std::sqrt(nu2 + eps);
    d[plane] = dp;
    const float ga = gv[c], be = bv[c], ta = tv[c];
    float* yp = out + plane * P;
    for (int64_t i = 0; i < P; ++i) {
      const float v = xp[i] / dp * ga + be;
      yp[i] = v >= ta ? v : ta;
    }
  }
  return y;
}

Var batch_norm(Var x, Var gamma, Var beta, float eps) {
  check_same_tape(x, gamma, "batch_norm");
  check_same_tape(x, beta, "batch_norm");
  const Shape xs = x.shape();
  if (xs.rank() != 2) fail(DN_EINVAL, "batch_norm: input " + xs.str() + " is not [N, C]");
  const int64_t N = xs[0], C = xs[1];
  if (gamma.shape() != Shape{C} || beta.shape() != Shape{C})
    fail(DN_EINVAL, "batch_norm: gamma " + gamma.shape().str() + " and beta " + beta.shape().str() + " for input " + xs.str());
  const Var y = x.tape->record(xs, &batch_norm_backward, {x, gamma, beta});
  Node& n = x.tape->node(y.id);
  n.ints = {N, C, 0, 0};
  n.floats[0] = eps;
  n.saved = x.tape->alloc(N * C + C);
  float* xhat = n.saved;
  float* rstd = n.saved + N * C;
  const float *xv = x.data(), *gv = gamma.data(), *bv = beta.data();
  float* out = n.value;
  for (int64_t c = 0; c < C; ++c) {
    double s = 0.0;
    for (int64_t b = 0; b < N; ++b) s += xv[b * C + c];
    const float mu = static_cast<float>(s / static_cast<double>(N));
    double v = 0.0;
    for (int64_t b = 0; b < N; ++b) {
      const float dlt = xv[b * C + c] - mu;
      v += static_cast<double>(dlt) * dlt;
    }
    const float sd = std::sqrt(static_cast<float>(v / static_cast<double>(N)) + eps);
    rstd[c] = 1.0f / sd;
    for (int64_t b = 0; b < N; ++b) {
      const float h = (xv[b * C + c] - mu) / sd;
      xhat[b * C + c] = h;
      out[b * C + c] = h * gv[c] + bv[c];
    }
  }
  return y;
}

}  // namespace dn::nn
