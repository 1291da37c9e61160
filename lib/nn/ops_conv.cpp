// Conv2d (VALID) and ConvTranspose2d (padding 0) as im2col/col2im around Eigen GEMMs. Frames are
// processed in chunks, one chunk per OpenMP thread at a time, so each GEMM is single-threaded, cache
// sized and wide (chunk frames x spatial columns). Weight gradients are summed per thread and then
// combined in thread order, which keeps results bitwise reproducible for a fixed thread count.
#include <Eigen/Core>
#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <vector>

#include "core/error.h"
#include "nn/gemm.h"
#include "nn/ops.h"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dn::nn {

namespace {

using MatR = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using CMap = Eigen::Map<const MatR>;

int thread_id() {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}
int max_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

// The im2col relation between an image [C, IH, IW] and a column matrix [C * kh * kw, PH * PW]:
// column (ph, pw) holds the kh x kw window at (ph * stride, pw * stride). For conv2d the image is the
// input; for the transposed conv it is the output.
struct Geometry {
  int64_t frames, channels, ih, iw, kh, kw, stride, ph, pw;
  int64_t image_size() const { return channels * ih * iw; }
  int64_t patches() const { return ph * pw; }
  int64_t rows() const { return channels * kh * kw; }
};

// Column phases of an image for a strided window: phase r (0 <= r < stride) holds the columns r, r + s,
// r + 2s, ... of every row, as [C, IH, width(r)], the phases one after another. A window row that starts
// at column kj reads phase kj % s contiguously from kj / s, so im2col copies and col2im adds whole runs
// (vectorised) instead of touching every s-th float (perf: the strided loops were 38% of a quick model
// update). Stride 1 needs no split: its one phase is the image itself.
constexpr int64_t kMaxStride = 8;

struct Phases {
  int64_t offset[kMaxStride] = {}, width[kMaxStride] = {};
  explicit Phases(const Geometry& g) {
    int64_t at = 0;
    for (int64_t r = 0; r < g.stride; ++r) {
      offset[r] = at;
      width[r] = (g.iw - r + g.stride - 1) / g.stride;
      at += g.channels * g.ih * width[r];
    }
  }
  // Where the window row of channel c, kernel offsets (ki, kj), output row p starts.
  int64_t at(const Geometry& g, int64_t c, int64_t ki, int64_t kj, int64_t p) const {
    const int64_t r = kj % g.stride;
    return offset[r] + (c * g.ih + p * g.stride + ki) * width[r] + kj / g.stride;
  }
};

// Per-thread scratch that grows once and is reused by every later call: no allocation on the hot path.
// 64-byte aligned like the arena: Eigen's vectorised sums (the bias gradients' rowwise().sum()) start
// their packets at the first aligned element, so a buffer whose address modulo 64 depended on the
// process's allocation history gave last-bit differences between a resumed run and an uninterrupted one
// (found by tests/reliability/kill_resume_test.sh).
float* thread_scratch(int slot, int64_t count) {
  struct Free {
    void operator()(float* p) const { std::free(p); }
  };
  struct Buffer {
    std::unique_ptr<float, Free> data;
    int64_t size = 0;
  };
  thread_local Buffer buffers[4];
  Buffer& b = buffers[slot];
  if (b.size < count) {
    const int64_t padded = (count + 15) / 16 * 16;  // aligned_alloc wants a multiple of the alignment
    b.data.reset(static_cast<float*>(std::aligned_alloc(64, static_cast<size_t>(padded) * sizeof(float))));
    if (!b.data) throw std::bad_alloc();
    b.size = padded;
  }
  return b.data.get();
}

// Writes frame columns into cols[:, 0:patches] of a matrix with leading dimension ld, of the image's
// values times `scale` (conv2d's input_scale: the same float product a scaling node would store; times 1
// is exact).
void im2col(const Geometry& g, const float* image, float* cols, int64_t ld, float scale = 1.0f) {
  const Phases ph(g);
  const float* phases = image;
  if (g.stride > 1) {
    float* split = thread_scratch(3, g.image_size());
    for (int64_t row = 0; row < g.channels * g.ih; ++row)
      for (int64_t r = 0; r < g.stride; ++r) {
        const float* src = image + row * g.iw + r;
        float* dst = split + ph.offset[r] + row * ph.width[r];
        for (int64_t j = 0; j < ph.width[r]; ++j) dst[j] = src[j * g.stride] * scale;
      }
    phases = split;
    scale = 1.0f;
  } else if (scale != 1.0f) {
    float* scaled = thread_scratch(3, g.image_size());
    for (int64_t i = 0; i < g.image_size(); ++i) scaled[i] = image[i] * scale;
    phases = scaled;
  }
  for (int64_t c = 0; c < g.channels; ++c)
    for (int64_t ki = 0; ki < g.kh; ++ki)
      for (int64_t kj = 0; kj < g.kw; ++kj) {
        float* row = cols + ((c * g.kh + ki) * g.kw + kj) * ld;
        for (int64_t p = 0; p < g.ph; ++p) {
          // runs are short (2 to 32 floats): an inline loop beats a memcpy call
          const float* src = phases + ph.at(g, c, ki, kj, p);
          float* dst = row + p * g.pw;
          for (int64_t q = 0; q < g.pw; ++q) dst[q] = src[q];
        }
      }
}

// Adds frame columns back into the image (the adjoint of im2col).
void col2im(const Geometry& g, const float* cols, int64_t ld, float* image) {
  const Phases ph(g);
  float* phases = image;
  if (g.stride > 1) {
    phases = thread_scratch(3, g.image_size());
    std::memset(phases, 0, static_cast<size_t>(g.image_size()) * sizeof(float));
  }
  for (int64_t c = 0; c < g.channels; ++c)
    for (int64_t ki = 0; ki < g.kh; ++ki)
      for (int64_t kj = 0; kj < g.kw; ++kj) {
        const float* row = cols + ((c * g.kh + ki) * g.kw + kj) * ld;
        for (int64_t p = 0; p < g.ph; ++p) {
          float* dst = phases + ph.at(g, c, ki, kj, p);
          const float* src = row + p * g.pw;
          for (int64_t q = 0; q < g.pw; ++q) dst[q] += src[q];
        }
      }
  if (g.stride > 1)
    for (int64_t row = 0; row < g.channels * g.ih; ++row)
      for (int64_t r = 0; r < g.stride; ++r) {
        const float* src = phases + ph.offset[r] + row * ph.width[r];
        float* dst = image + row * g.iw + r;
        for (int64_t j = 0; j < ph.width[r]; ++j) dst[j * g.stride] += src[j];
      }
}

// Frames per chunk: about 1 MiB of columns, enough for wide GEMMs while the chunk stays in L2/L3.
int64_t chunk_frames(const Geometry& g) {
  const int64_t per_frame = std::max<int64_t>(1, g.rows() * g.patches());
  return std::clamp<int64_t>((int64_t{1} << 18) / per_frame, 1, std::max<int64_t>(g.frames, 1));
}

float activate(float v, bool relu) { return relu && v < 0.0f ? 0.0f : v; }

// Node layout shared by both ops: inputs x, w[, b]; ints = {stride, relu}; floats[0] = conv2d's input scale.
struct ConvNode {
  const float *x, *w, *b, *y, *gy;
  float *gx, *gw, *gb;
  bool relu;
  bool gx_fresh;  // gx is uninitialised: each frame's gradient is written, not added (Tape::grad_of)
};

ConvNode unpack(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const int32_t ix = t.input(n, 0), iw = t.input(n, 1), ib = n.input_count == 3 ? t.input(n, 2) : -1;
  bool fresh = false;
  float* gx = t.grad_of(ix, &fresh);
  return ConvNode{t.node(ix).value, t.node(iw).value, ib >= 0 ? t.node(ib).value : nullptr, n.value, n.grad,
                  gx,   t.grad_of(iw),     ib >= 0 ? t.grad_of(ib) : nullptr, n.ints[1] != 0, fresh};
}

// Sums per-thread partials [threads][count] into dst in thread order.
void reduce_partials(const float* partials, int64_t threads, int64_t count, float* dst) {
  for (int64_t t = 0; t < threads; ++t)
    for (int64_t i = 0; i < count; ++i) dst[i] += partials[t * count + i];
}

// ---- conv2d: image = input x [C, H, W]; columns [C*k*k, OH*OW]; weights [O, C*k*k] ----
Geometry conv_geometry(const Shape& x, const Shape& w, int64_t stride) {
  return Geometry{x[0], x[1], x[2], x[3], w[2], w[3], stride, (x[2] - w[2]) / stride + 1, (x[3] - w[3]) / stride + 1};
}

void conv2d_forward(const Geometry& g, int64_t out_ch, const float* x, const float* w, const float* b, bool relu,
                    float scale, float* y) {
  const int64_t chunk = chunk_frames(g), chunks = (g.frames + chunk - 1) / chunk, P = g.patches(), K = g.rows();
  // chunks handed out dynamically: each frame's output is its own, whichever thread computes it, and a
  // thread the machine's other work preempts holds up only its current chunk
  const ProductSignalHold hold;  // once for the region's products (nn/gemm.h)
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t c = 0; c < chunks; ++c) {
    const int64_t f0 = c * chunk, nf = std::min(chunk, g.frames - f0), ld = nf * P;
    float* cols = thread_scratch(0, K * ld);
    // one frame (the 3x3 convs of 84-pixel stacks): [O, P] is the output's own layout, so the GEMM writes
    // it in place and the bias and activation follow there
    float* res = nf == 1 ? y + f0 * out_ch * P : thread_scratch(1, out_ch * ld);
    for (int64_t f = 0; f < nf; ++f) im2col(g, x + (f0 + f) * g.image_size(), cols + f * P, ld, scale);
    gemm(false, false, out_ch, ld, K, 1.0f, w, K, cols, ld, 0.0f, res, ld);
    for (int64_t f = 0; f < nf; ++f)
      for (int64_t o = 0; o < out_ch; ++o) {
        float* dst = y + ((f0 + f) * out_ch + o) * P;
        const float* src = res + o * ld + f * P;
        const float bias = b ? b[o] : 0.0f;
        for (int64_t p = 0; p < P; ++p) dst[p] = activate(src[p] + bias, relu);
      }
  }
}

void conv2d_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const ConvNode c = unpack(t, id);
  const Geometry g = conv_geometry(t.node(t.input(n, 0)).shape, t.node(t.input(n, 1)).shape, n.ints[0]);
  const int64_t O = n.shape[1], P = g.patches(), K = g.rows();
  const int64_t chunk = chunk_frames(g), chunks = (g.frames + chunk - 1) / chunk;
  const float scale = n.floats[0];
  // Weight and bias gradients summed per slot: slot s owns the chunks [s * chunks / S, (s + 1) * chunks / S)
  // and sums them in order; the slots (4 per thread) go to the threads dynamically (a thread the machine's
  // other work preempts holds up only its current slot) and are combined in slot order afterwards, so the
  // bits depend on the thread count alone, not on which thread ran which slot.
  const int64_t slots = std::min<int64_t>(chunks, 4 * max_threads());
  float* gw_part = c.gw ? t.scratch(slots * O * K) : nullptr;
  float* gb_part = c.gb ? t.scratch(slots * O) : nullptr;
  const ProductSignalHold hold;  // once for the region's products (nn/gemm.h)
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t slot = 0; slot < slots; ++slot)
  for (int64_t ci = slot * chunks / slots; ci < (slot + 1) * chunks / slots; ++ci) {
    const int64_t tid = slot;
    const int64_t f0 = ci * chunk, nf = std::min(chunk, g.frames - f0), ld = nf * P;
    // one frame without a ReLU: the output gradient [O, P] is the GEMMs' operand as it stands
    const float* gres = c.gy + f0 * O * P;
    if (nf > 1 || c.relu) {
      float* masked = thread_scratch(1, O * ld);
      for (int64_t f = 0; f < nf; ++f)
        for (int64_t o = 0; o < O; ++o) {
          const int64_t at = ((f0 + f) * O + o) * P;
          float* dst = masked + o * ld + f * P;
          for (int64_t p = 0; p < P; ++p) dst[p] = !c.relu || c.y[at + p] > 0.0f ? c.gy[at + p] : 0.0f;
        }
      gres = masked;
    }
    const CMap G(gres, O, ld);
    if (gb_part) Eigen::Map<Eigen::VectorXf>(gb_part + tid * O, O) += G.rowwise().sum();
    float* cols = thread_scratch(0, K * ld);
    if (gw_part) {
      for (int64_t f = 0; f < nf; ++f) im2col(g, c.x + (f0 + f) * g.image_size(), cols + f * P, ld, scale);
      // as its transpose [K, O] = cols gres^T: the long sum over the frame's patches is then the GEMM's
      // inner dimension on both operands' rows (1.7x the rate of [O, K] = gres cols^T at O = 32, K = 288)
      gemm(false, true, K, O, ld, 1.0f, cols, ld, gres, ld, 1.0f, gw_part + tid * O * K, O);
    }
    if (c.gx) {
      gemm(true, false, K, ld, O, 1.0f, c.w, K, gres, ld, 0.0f, cols, ld);
      for (int64_t f = 0; f < nf; ++f) {
        float* gx = c.gx + (f0 + f) * g.image_size();
        if (scale != 1.0f) {
          // the gradient of the scaled image, then times the scale into x's (as a scaling node's backward)
          float* gi = thread_scratch(2, g.image_size());
          std::memset(gi, 0, static_cast<size_t>(g.image_size()) * sizeof(float));
          col2im(g, cols + f * P, ld, gi);
          for (int64_t i = 0; i < g.image_size(); ++i) gx[i] = (c.gx_fresh ? 0.0f : gx[i]) + gi[i] * scale;
          continue;
        }
        if (c.gx_fresh) std::memset(gx, 0, static_cast<size_t>(g.image_size()) * sizeof(float));  // in cache, per thread
        col2im(g, cols + f * P, ld, gx);
      }
    }
  }
  if (gw_part)  // the partials [slots][K, O] into gw [O, K], in slot order
    for (int64_t tp = 0; tp < slots; ++tp)
      for (int64_t o = 0; o < O; ++o)
        for (int64_t k = 0; k < K; ++k) c.gw[o * K + k] += gw_part[(tp * K + k) * O + o];
  if (gb_part) reduce_partials(gb_part, slots, O, c.gb);
}

// ---- conv_transpose2d: image = output y [Cout, OH, OW]; columns [Cout*k*k, H*W]; weights [Cin, Cout*k*k] ----
Geometry deconv_geometry(const Shape& x, const Shape& w, int64_t stride) {
  return Geometry{x[0], w[1], (x[2] - 1) * stride + w[2], (x[3] - 1) * stride + w[3], w[2], w[3], stride, x[2], x[3]};
}

// Gathers input frames [Cin, P] side by side into xin [Cin, nf * P].
void gather_frames(const float* x, int64_t f0, int64_t nf, int64_t cin, int64_t P, float* xin) {
  const int64_t ld = nf * P;
  for (int64_t f = 0; f < nf; ++f)
    for (int64_t ch = 0; ch < cin; ++ch)
      std::memcpy(xin + ch * ld + f * P, x + ((f0 + f) * cin + ch) * P, static_cast<size_t>(P) * sizeof(float));
}

void deconv_forward(const Geometry& g, int64_t cin, const float* x, const float* w, const float* b, bool relu,
                    float* y) {
  const int64_t chunk = chunk_frames(g), chunks = (g.frames + chunk - 1) / chunk, P = g.patches(), K = g.rows();
  const int64_t plane = g.ih * g.iw;
  const ProductSignalHold hold;  // once for the region's products (nn/gemm.h)
#pragma omp parallel for schedule(static)
  for (int64_t c = 0; c < chunks; ++c) {
    const int64_t f0 = c * chunk, nf = std::min(chunk, g.frames - f0), ld = nf * P;
    float* xin = thread_scratch(1, cin * ld);
    float* cols = thread_scratch(0, K * ld);
    gather_frames(x, f0, nf, cin, P, xin);
    gemm(true, false, K, ld, cin, 1.0f, w, K, xin, ld, 0.0f, cols, ld);
    for (int64_t f = 0; f < nf; ++f) {
      float* img = y + (f0 + f) * g.image_size();
      std::memset(img, 0, static_cast<size_t>(g.image_size()) * sizeof(float));
      col2im(g, cols + f * P, ld, img);
      for (int64_t ch = 0; ch < g.channels; ++ch) {
        const float bias = b ? b[ch] : 0.0f;
        float* plane_ptr = img + ch * plane;
        for (int64_t i = 0; i < plane; ++i) plane_ptr[i] = activate(plane_ptr[i] + bias, relu);
      }
    }
  }
}

void deconv_backward(Tape& t, int32_t id) {
  const Node& n = t.node(id);
  const ConvNode c = unpack(t, id);
  const Shape& xs = t.node(t.input(n, 0)).shape;
  const Geometry g = deconv_geometry(xs, t.node(t.input(n, 1)).shape, n.ints[0]);
  const int64_t cin = xs[1], P = g.patches(), K = g.rows(), plane = g.ih * g.iw;
  const int64_t chunk = chunk_frames(g), chunks = (g.frames + chunk - 1) / chunk;
  const int threads = max_threads();
  float* gw_part = c.gw ? t.scratch(threads * cin * K) : nullptr;
  float* gb_part = c.gb ? t.scratch(threads * g.channels) : nullptr;
  const ProductSignalHold hold;  // once for the region's products (nn/gemm.h)
#pragma omp parallel for schedule(static)
  for (int64_t ci = 0; ci < chunks; ++ci) {
    const int tid = thread_id();
    const int64_t f0 = ci * chunk, nf = std::min(chunk, g.frames - f0), ld = nf * P;
    float* gcols = thread_scratch(0, K * ld);
    float* masked = c.relu ? thread_scratch(2, g.image_size()) : nullptr;
    for (int64_t f = 0; f < nf; ++f) {
      const int64_t at = (f0 + f) * g.image_size();
      // the output gradient through the ReLU, once per frame (im2col then copies it k*k/stride^2 times)
      const float* gy = c.gy + at;
      if (masked) {
        const float* y = c.y + at;
        for (int64_t i = 0; i < g.image_size(); ++i) masked[i] = y[i] > 0.0f ? gy[i] : 0.0f;
        gy = masked;
      }
      im2col(g, gy, gcols + f * P, ld);
      if (gb_part)
        for (int64_t ch = 0; ch < g.channels; ++ch) {
          float s = 0.0f;
          for (int64_t i = ch * plane; i < (ch + 1) * plane; ++i) s += gy[i];
          gb_part[tid * g.channels + ch] += s;
        }
    }
    float* xin = thread_scratch(1, cin * ld);
    if (gw_part) {
      gather_frames(c.x, f0, nf, cin, P, xin);
      gemm(false, true, cin, K, ld, 1.0f, xin, ld, gcols, ld, 1.0f, gw_part + tid * cin * K, K);
    }
    if (c.gx) {
      gemm(false, false, cin, ld, K, 1.0f, c.w, K, gcols, ld, 0.0f, xin, ld);
      for (int64_t f = 0; f < nf; ++f)
        for (int64_t ch = 0; ch < cin; ++ch) {
          float* dst = c.gx + ((f0 + f) * cin + ch) * P;
          const float* src = xin + ch * ld + f * P;
          if (c.gx_fresh)
            std::memcpy(dst, src, static_cast<size_t>(P) * sizeof(float));
          else
            for (int64_t p = 0; p < P; ++p) dst[p] += src[p];
        }
    }
  }
  if (gw_part) reduce_partials(gw_part, threads, cin * K, c.gw);
  if (gb_part) reduce_partials(gb_part, threads, g.channels, c.gb);
}

Var record_conv(Var x, Var w, Var b, const Shape& out, BackwardFn backward, int stride, Activation act) {
  if (act == Activation::elu) fail(DN_EINVAL, "convolutions fuse only relu, not elu");
  const Var y = b.valid() ? x.tape->record(out, backward, {x, w, b}) : x.tape->record(out, backward, {x, w});
  x.tape->node(y.id).ints = {stride, act == Activation::relu ? 1 : 0, 0, 0};
  return y;
}

void check_conv_args(Var x, Var w, Var b, int stride, int64_t bias_size, const char* op) {
  check_same_tape(x, w, op);
  if (x.shape().rank() != 4 || w.shape().rank() != 4 || stride < 1 || stride > kMaxStride)
    fail(DN_EINVAL, std::string(op) + ": needs x [N, C, H, W], w of rank 4 and a stride in [1, " +
                        std::to_string(kMaxStride) + "]; got " + x.shape().str() + ", " + w.shape().str() +
                        ", stride " + std::to_string(stride));
  if (b.valid()) {
    check_same_tape(x, b, op);
    if (!(b.shape() == Shape{bias_size}))
      fail(DN_EINVAL, std::string(op) + ": bias " + b.shape().str() + " for weight " + w.shape().str());
  }
}

}  // namespace

Var conv2d(Var x, Var w, Var b, int stride, Activation act, float input_scale) {
  check_conv_args(x, w, b, stride, w.shape()[0], "conv2d");
  const Shape &xs = x.shape(), &ws = w.shape();
  if (xs[1] != ws[1] || xs[2] < ws[2] || xs[3] < ws[3])
    fail(DN_EINVAL, "conv2d: input " + xs.str() + " does not fit weight " + ws.str());
  const Geometry g = conv_geometry(xs, ws, stride);
  const Var y = record_conv(x, w, b, Shape{xs[0], ws[0], g.ph, g.pw}, &conv2d_backward, stride, act);
  x.tape->node(y.id).floats[0] = input_scale;
  conv2d_forward(g, ws[0], x.data(), w.data(), b.valid() ? b.data() : nullptr, act == Activation::relu, input_scale,
                 x.tape->node(y.id).value);
  return y;
}

Var conv_transpose2d(Var x, Var w, Var b, int stride, Activation act) {
  check_conv_args(x, w, b, stride, w.shape()[1], "conv_transpose2d");
  const Shape &xs = x.shape(), &ws = w.shape();
  if (xs[1] != ws[0]) fail(DN_EINVAL, "conv_transpose2d: input " + xs.str() + " does not fit weight " + ws.str());
  const Geometry g = deconv_geometry(xs, ws, stride);
  const Var y = record_conv(x, w, b, Shape{xs[0], ws[1], g.ih, g.iw}, &deconv_backward, stride, act);
  deconv_forward(g, xs[1], x.data(), w.data(), b.valid() ? b.data() : nullptr, act == Activation::relu,
                 x.tape->node(y.id).value);
  return y;
}

}  // namespace dn::nn
