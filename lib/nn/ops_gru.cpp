// Fused torch.nn.GRUCell: two GEMMs for the gate pre-activations, then one pass for the gates.
// Saved per row: r, z, n and the hidden candidate term W_hn h + b_hn, which the backward pass needs.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "nn/gemm.h"
#include "nn/ops.h"
#include "nn/threads.h"

namespace dn::nn {

namespace {

using MatR = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Map = Eigen::Map<MatR>;
using CMap = Eigen::Map<const MatR>;
using CVec = Eigen::Map<const Eigen::RowVectorXf>;
using Vec = Eigen::Map<Eigen::RowVectorXf>;

// Inputs x, h, w_ih, w_hh, b_ih, b_hh; ints = {rows, input, hidden}; saved = [rows, 4H] of (r, z, n, hn).
void gru_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int64_t rows = n.ints[0], in = n.ints[1], H = n.ints[2];
  const int32_t ix = t.input(n, 0), ih = t.input(n, 1), iwi = t.input(n, 2), iwh = t.input(n, 3);
  const int32_t ibi = t.input(n, 4), ibh = t.input(n, 5);
  const float* h = t.node(ih).value;
  // d(gi) and d(gh): pre-activation gradients of the input and hidden GEMMs, [rows, 3H] each.
  float* dgi = t.scratch(rows * 3 * H, false);  // every element is written below
  float* dgh = t.scratch(rows * 3 * H, false);
  bool gh_fresh = false;
  float* gh_prev = t.grad_of(ih, &gh_fresh);
  for (int64_t r = 0; r < rows; ++r) {
    const float* s = n.saved + r * 4 * H;
    const float* g = n.grad + r * H;
    float* di = dgi + r * 3 * H;
    float* dh = dgh + r * 3 * H;
    for (int64_t j = 0; j < H; ++j) {
      const float rg = s[j], zg = s[H + j], ng = s[2 * H + j], hn = s[3 * H + j], hp = h[r * H + j];
      const float dn = g[j] * (1.0f - zg) * (1.0f - ng * ng);
      const float dz = g[j] * (hp - ng) * zg * (1.0f - zg);
      const float dr = dn * hn * rg * (1.0f - rg);
      di[j] = dr;
      di[H + j] = dz;
      di[2 * H + j] = dn;
      dh[j] = dr;
      dh[H + j] = dz;
      dh[2 * H + j] = dn * rg;
      if (gh_prev) gh_prev[r * H + j] = (gh_fresh ? 0.0f : gh_prev[r * H + j]) + g[j] * zg;
    }
  }
  const CMap Di(dgi, rows, 3 * H), Dh(dgh, rows, 3 * H);
  const GemmThreads threads(rows, 3 * H, std::max(in, H));
  bool fresh = false;
  if (float* gx = t.grad_of(ix, &fresh))
    gemm(false, false, rows, in, 3 * H, 1.0f, dgi, 3 * H, t.node(iwi).value, in, fresh ? 0.0f : 1.0f, gx, in);  // gx += Di W_ih
  if (gh_prev)
    gemm(false, false, rows, H, 3 * H, 1.0f, dgh, 3 * H, t.node(iwh).value, H, 1.0f, gh_prev, H);  // += Dh W_hh
  if (float* g = t.grad_of(iwi))
    gemm(true, false, 3 * H, in, rows, 1.0f, dgi, 3 * H, t.node(ix).value, in, 1.0f, g, in);  // += Di^T x
  if (float* g = t.grad_of(iwh))
    gemm(true, false, 3 * H, H, rows, 1.0f, dgh, 3 * H, h, H, 1.0f, g, H);  // += Dh^T h
  if (float* g = t.grad_of(ibi)) Vec(g, 3 * H) += Di.colwise().sum();
  if (float* g = t.grad_of(ibh)) Vec(g, 3 * H) += Dh.colwise().sum();
}

}  // namespace

Var gru_cell(Var x, Var h, Var w_ih, Var w_hh, Var b_ih, Var b_hh) {
  for (Var v : {h, w_ih, w_hh, b_ih, b_hh}) check_same_tape(x, v, "gru_cell");
  const Shape &xs = x.shape(), &hs = h.shape();
  if (xs.rank() != 2 || hs.rank() != 2 || xs[0] != hs[0])
    fail(DN_EINVAL, "gru_cell: x " + xs.str() + " and h " + hs.str() + " must be [N, I] and [N, H]");
  const int64_t rows = xs[0], in = xs[1], H = hs[1];
  if (!(w_ih.shape() == Shape{3 * H, in}) || !(w_hh.shape() == Shape{3 * H, H}) || !(b_ih.shape() == Shape{3 * H}) ||
      !(b_hh.shape() == Shape{3 * H}))
    fail(DN_EINVAL, "gru_cell: weights " + w_ih.shape().str() + ", " + w_hh.shape().str() + " do not fit input " +
                        std::to_string(in) + " and hidden " + std::to_string(H));
  Tape& t = *x.tape;
  const Var y = t.record(hs, &gru_backward, {x, h, w_ih, w_hh, b_ih, b_hh});
  Node& n = t.node(y.id);
  n.ints = {rows, in, H, 0};
  n.saved = t.alloc(rows * 4 * H);
  float* gi = t.alloc(rows * 3 * H);
  float* gh = t.alloc(rows * 3 * H);
  Map Gi(gi, rows, 3 * H), Gh(gh, rows, 3 * H);
  const GemmThreads threads(rows, 3 * H, std::max(in, H));
  gemm(false, true, rows, 3 * H, in, 1.0f, x.data(), in, w_ih.data(), in, 0.0f, gi, 3 * H);
  Gi.rowwise() += CVec(b_ih.data(), 3 * H);
  gemm(false, true, rows, 3 * H, H, 1.0f, h.data(), H, w_hh.data(), H, 0.0f, gh, 3 * H);
  Gh.rowwise() += CVec(b_hh.data(), 3 * H);
  // The gates on whole rows with Eigen's vectorised exp and tanh (libm's scalar tanhf cost ~5% of a run).
  using Arr = Eigen::Map<Eigen::ArrayXf>;
  using CArr = Eigen::Map<const Eigen::ArrayXf>;
  const float* hv = h.data();
  for (int64_t r = 0; r < rows; ++r) {
    const float* a = gi + r * 3 * H;
    const float* b = gh + r * 3 * H;
    float* s = n.saved + r * 4 * H;
    Arr rg(s, H), zg(s + H, H), ng(s + 2 * H, H), hn(s + 3 * H, H);
    rg = 1.0f / (1.0f + (-(CArr(a, H) + CArr(b, H))).exp());
    zg = 1.0f / (1.0f + (-(CArr(a + H, H) + CArr(b + H, H))).exp());
    hn = CArr(b + 2 * H, H);
    ng = (CArr(a + 2 * H, H) + rg * hn).tanh();
    Arr(n.value + r * H, H) = (1.0f - zg) * ng + zg * CArr(hv + r * H, H);
  }
  return y;
}

}  // namespace dn::nn
