// Conv2d (VALID) and ConvTranspose2d (padding 0) as im2col/col2im around Eigen GEMMs. Frames are
// processed in chunks, one chunk per OpenMP thread at a time, so each GEMM is single-threaded, cache
// sized and wide (chunk frames x spatial columns). Weight gradients are summed per thread and then
// combined in thread order, which keeps results bitwise reproducible for a fixed thread count.
// Where oneDNN is built in, conv2d layers with at least kOneDnnMinPatches output positions run on its
// direct convolutions instead (blocked layouts, reordered from and to NCHW around each call): they skip
// the column matrix, which im2col expands 4x (4x4 kernels at stride 2). The transposed convolutions stay
// on im2col/col2im, which measured faster than oneDNN's (README, Performance: "Convolutions on oneDNN").
#include <Eigen/Core>
#include <algorithm>
#include <cstring>
#include <map>
#include <memory>
#include <tuple>
#include <unordered_map>
#include <vector>

#include "core/error.h"
#include "nn/flops.h"
#include "nn/gemm.h"
#include "nn/ops.h"
#include "nn/threads.h"

#ifdef _OPENMP
#include <omp.h>
#endif
#ifdef DENOISE_HAVE_ONEDNN
#include <oneapi/dnnl/dnnl.hpp>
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
float* thread_scratch(int slot, int64_t count) {
  thread_local std::vector<float> buffers[4];
  auto& b = buffers[slot];
  if (static_cast<int64_t>(b.size()) < count) b.resize(static_cast<size_t>(count));
  return b.data();
}

// Writes frame columns into cols[:, 0:patches] of a matrix with leading dimension ld.
void im2col(const Geometry& g, const float* image, float* cols, int64_t ld) {
  const Phases ph(g);
  const float* phases = image;
  if (g.stride > 1) {
    float* split = thread_scratch(3, g.image_size());
    for (int64_t row = 0; row < g.channels * g.ih; ++row)
      for (int64_t r = 0; r < g.stride; ++r) {
        const float* src = image + row * g.iw + r;
        float* dst = split + ph.offset[r] + row * ph.width[r];
        for (int64_t j = 0; j < ph.width[r]; ++j) dst[j] = src[j * g.stride];
      }
    phases = split;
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

// Node layout shared by both ops: inputs x, w[, b]; ints = {stride, relu}.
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
void reduce_partials(const float* partials, int threads, int64_t count, float* dst) {
  for (int t = 0; t < threads; ++t)
    for (int64_t i = 0; i < count; ++i) dst[i] += partials[t * count + i];
}

#ifdef DENOISE_HAVE_ONEDNN
// ---- conv2d on oneDNN: one cached plan per shape and thread ----
// Output positions per frame from which a conv2d runs on oneDNN. Measured (1 and 2 threads, 512 and 2500
// frames, the quick video nets' encoder): oneDNN 1.4-3.3x faster at 961, 196 and 36 positions, 1.2x slower
// at 4 (the last 6x6 -> 2x2 layer, where the column matrix is small).
constexpr int64_t kOneDnnMinPatches = 16;

namespace onednn {

using dnnl::memory;
using Tag = memory::format_tag;

struct Plan {
  memory::desc plain_src, plain_w, plain_dst, plain_bias;
  dnnl::convolution_forward::primitive_desc fwd_pd;
  dnnl::convolution_backward_data::primitive_desc data_pd;
  dnnl::convolution_backward_weights::primitive_desc weights_pd;
  dnnl::convolution_forward fwd;
  dnnl::convolution_backward_data data;
  dnnl::convolution_backward_weights weights;
};

struct Context {
  dnnl::engine engine{dnnl::engine::kind::cpu, 0};
  dnnl::stream stream{engine};
  std::map<std::tuple<int64_t, int64_t, int64_t, int64_t, int64_t, int64_t, int64_t, bool, bool>, std::unique_ptr<Plan>> plans;
  std::vector<float> buffers[7];  // grown once, reused: blocked copies of a chunk's tensors, its ReLU mask
};

// Primitives are built once per shape (oneDNN JIT-compiles them) and per thread (eval workers encode
// frames in their own threads; a Plan is only ever used by the thread that made it).
Context& context() {
  thread_local Context c;
  return c;
}

const Plan& plan(const Geometry& g, int64_t out_ch, bool bias, bool relu) {
  Context& c = context();
  auto& slot = c.plans[{g.frames, g.channels, g.ih, g.iw, out_ch, g.kh * 1000 + g.kw, g.stride, bias, relu}];
  if (slot) return *slot;
  auto p = std::make_unique<Plan>();
  const memory::dims src{g.frames, g.channels, g.ih, g.iw}, w{out_ch, g.channels, g.kh, g.kw},
      dst{g.frames, out_ch, g.ph, g.pw}, strides{g.stride, g.stride}, pad{0, 0};
  const auto f32 = memory::data_type::f32;
  p->plain_src = memory::desc(src, f32, Tag::nchw);
  p->plain_w = memory::desc(w, f32, Tag::oihw);
  p->plain_dst = memory::desc(dst, f32, Tag::nchw);
  p->plain_bias = memory::desc({out_ch}, f32, Tag::x);
  const memory::desc any_src(src, f32, Tag::any), any_w(w, f32, Tag::any), any_dst(dst, f32, Tag::any);
  dnnl::primitive_attr attr;
  if (relu) {
    dnnl::post_ops ops;
    ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu, 0.0f, 0.0f);
    attr.set_post_ops(ops);
  }
  const auto direct = dnnl::algorithm::convolution_direct;
  const auto training = dnnl::prop_kind::forward_training;
  p->fwd_pd = bias ? dnnl::convolution_forward::primitive_desc(
                         {training, direct, any_src, any_w, p->plain_bias, any_dst, strides, pad, pad}, attr, c.engine)
                   : dnnl::convolution_forward::primitive_desc(
                         {training, direct, any_src, any_w, any_dst, strides, pad, pad}, attr, c.engine);
  p->data_pd = dnnl::convolution_backward_data::primitive_desc({direct, any_src, any_w, any_dst, strides, pad, pad},
                                                               c.engine, p->fwd_pd);
  p->weights_pd = bias ? dnnl::convolution_backward_weights::primitive_desc(
                             {direct, any_src, any_w, p->plain_bias, any_dst, strides, pad, pad}, c.engine, p->fwd_pd)
                       : dnnl::convolution_backward_weights::primitive_desc(
                             {direct, any_src, any_w, any_dst, strides, pad, pad}, c.engine, p->fwd_pd);
  p->fwd = dnnl::convolution_forward(p->fwd_pd);
  p->data = dnnl::convolution_backward_data(p->data_pd);
  p->weights = dnnl::convolution_backward_weights(p->weights_pd);
  slot = std::move(p);
  return *slot;
}

// `data` as a memory of layout `want`: itself when `want` is its plain layout, else a blocked copy in
// buffers[slot] (with `copy`, the values reordered into it).
memory view(const memory::desc& plain, const memory::desc& want, const float* data, int slot, bool copy) {
  Context& c = context();
  memory m(plain, c.engine, const_cast<float*>(data));
  if (want == plain) return m;
  auto& b = c.buffers[slot];
  if (b.size() < want.get_size() / sizeof(float)) b.resize(want.get_size() / sizeof(float));
  memory blocked(want, c.engine, b.data());
  if (copy) dnnl::reorder(m, blocked).execute(c.stream, m, blocked);
  return blocked;
}

// Writes `from` (a primitive's output, in its layout) into plain `out`: copied, or added to what `out`
// holds (through buffers[slot] when `from` is blocked).
void store(memory from, const memory::desc& plain, float* out, bool add, int slot) {
  Context& c = context();
  const int64_t count = static_cast<int64_t>(plain.get_size() / sizeof(float));
  const float* values = static_cast<const float*>(from.get_data_handle());
  if (!(from.get_desc() == plain)) {
    float* target = out;
    if (add) {
      auto& b = c.buffers[slot];
      if (static_cast<int64_t>(b.size()) < count) b.resize(static_cast<size_t>(count));
      target = b.data();
    }
    memory m(plain, c.engine, target);
    dnnl::reorder(from, m).execute(c.stream, from, m);
    values = target;
  } else if (!add && values != out) {
    std::memcpy(out, values, static_cast<size_t>(count) * sizeof(float));
  }
  if (add) {
#pragma omp parallel for schedule(static) if (count > (1 << 16))
    for (int64_t i = 0; i < count; ++i) out[i] += values[i];
  }
}

void forward_chunk(const Geometry& g, int64_t out_ch, const float* x, const float* w, const float* b, bool relu,
                   float* y) {
  const Plan& p = plan(g, out_ch, b != nullptr, relu);
  Context& c = context();
  add_gemm_flops(out_ch, g.frames * g.patches(), g.rows());
  const memory src = view(p.plain_src, p.fwd_pd.src_desc(), x, 0, true);
  const memory wm = view(p.plain_w, p.fwd_pd.weights_desc(), w, 1, true);
  const memory dst = view(p.plain_dst, p.fwd_pd.dst_desc(), y, 2, false);
  std::unordered_map<int, memory> args{{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, wm}, {DNNL_ARG_DST, dst}};
  if (b) args.emplace(DNNL_ARG_BIAS, memory(p.plain_bias, c.engine, const_cast<float*>(b)));
  p.fwd.execute(c.stream, args);
  store(dst, p.plain_dst, y, false, 3);
  c.stream.wait();
}

// gres: the output gradient through the activation, plain [N, O, OH, OW].
void backward_chunk(const Geometry& g, int64_t out_ch, const float* gres, const float* x, const float* w, float* gx,
                    bool gx_fresh, float* gw, float* gb) {
  const Plan& p = plan(g, out_ch, gb != nullptr, false);
  Context& c = context();
  if (gw) {
    add_gemm_flops(out_ch, g.rows(), g.frames * g.patches());
    const memory src = view(p.plain_src, p.weights_pd.src_desc(), x, 0, true);
    const memory gdst = view(p.plain_dst, p.weights_pd.diff_dst_desc(), gres, 2, true);
    const memory::desc& gw_desc = p.weights_pd.diff_weights_desc();
    auto& gw_buffer = c.buffers[1];
    if (gw_buffer.size() < gw_desc.get_size() / sizeof(float)) gw_buffer.resize(gw_desc.get_size() / sizeof(float));
    const memory gwm(gw_desc, c.engine, gw_buffer.data());
    std::vector<float> gb_now(gb ? static_cast<size_t>(out_ch) : 0);
    std::unordered_map<int, memory> args{{DNNL_ARG_SRC, src}, {DNNL_ARG_DIFF_DST, gdst}, {DNNL_ARG_DIFF_WEIGHTS, gwm}};
    if (gb) args.emplace(DNNL_ARG_DIFF_BIAS, memory(p.plain_bias, c.engine, gb_now.data()));
    p.weights.execute(c.stream, args);
    store(gwm, p.plain_w, gw, true, 3);
    for (int64_t o = 0; o < static_cast<int64_t>(gb_now.size()); ++o) gb[o] += gb_now[static_cast<size_t>(o)];
  } else if (gb) {
    // The bias gradient alone (frozen weights): sums over frames and positions, in a fixed order.
    const int64_t P = g.patches();
    for (int64_t f = 0; f < g.frames; ++f)
      for (int64_t o = 0; o < out_ch; ++o) {
        const float* row = gres + (f * out_ch + o) * P;
        float sum = 0.0f;
        for (int64_t i = 0; i < P; ++i) sum += row[i];
        gb[o] += sum;
      }
  }
  if (gx) {
    add_gemm_flops(g.rows(), g.frames * g.patches(), out_ch);
    // The weights pass's blocked output gradient (buffers[2]) is reused when both passes want one layout.
    const bool reuse = gw && p.data_pd.diff_dst_desc() == p.weights_pd.diff_dst_desc();
    const memory gdst = view(p.plain_dst, p.data_pd.diff_dst_desc(), gres, 2, !reuse);
    const memory wm = view(p.plain_w, p.data_pd.weights_desc(), w, 1, true);
    const memory gsrc = view(p.plain_src, p.data_pd.diff_src_desc(), gx_fresh ? gx : nullptr, 0, false);
    // A plain diff_src written in place needs gx's own memory (gx_fresh) or a scratch buffer to add from.
    memory out = gsrc;
    if (gsrc.get_data_handle() == nullptr) {
      auto& b = c.buffers[4];
      if (b.size() < p.plain_src.get_size() / sizeof(float)) b.resize(p.plain_src.get_size() / sizeof(float));
      out = memory(p.plain_src, c.engine, b.data());
    }
    p.data.execute(c.stream, {{DNNL_ARG_DIFF_DST, gdst}, {DNNL_ARG_WEIGHTS, wm}, {DNNL_ARG_DIFF_SRC, out}});
    store(out, p.plain_src, gx, !gx_fresh, 5);
  }
  c.stream.wait();
}

// Frames per oneDNN call: the blocked copies of one call's tensors stay a few MiB (whole-batch copies added
// 100 MiB to the peak RSS of a quick model update, more at 50 x 50), and a chunk's data stays in cache.
// Chunks run one after another (oneDNN threads each), their weight gradients added in order.
constexpr int64_t kOneDnnChunkFrames = 64;

template <class Fn>
void for_chunks(const Geometry& g, Fn fn) {
  for (int64_t f0 = 0; f0 < g.frames; f0 += kOneDnnChunkFrames) {
    Geometry chunk = g;
    chunk.frames = std::min(kOneDnnChunkFrames, g.frames - f0);
    fn(chunk, f0);
  }
}

void forward(const Geometry& g, int64_t out_ch, const float* x, const float* w, const float* b, bool relu, float* y) {
  for_chunks(g, [&](const Geometry& c, int64_t f0) {
    forward_chunk(c, out_ch, x + f0 * g.image_size(), w, b, relu, y + f0 * out_ch * g.patches());
  });
}

// gy: the output gradient; with relu, masked by the stored output y chunk by chunk (a whole-batch mask held
// 470 MiB at 50 x 50 with the paper's nets): in place when the tape recycles gradients (gy_own: the node's
// own buffer, which nothing reads after this step), else in a chunk-sized buffer.
void backward(const Geometry& g, int64_t out_ch, const float* gy, float* gy_own, const float* y, bool relu,
              const float* x, const float* w, float* gx, bool gx_fresh, float* gw, float* gb) {
  for_chunks(g, [&](const Geometry& c, int64_t f0) {
    const int64_t at = f0 * out_ch * g.patches(), count = c.frames * out_ch * g.patches();
    const float* gres = gy + at;
    if (relu) {
      float* masked = gy_own ? gy_own + at : nullptr;
      if (!masked) {
        auto& b = context().buffers[6];
        if (static_cast<int64_t>(b.size()) < count) b.resize(static_cast<size_t>(count));
        masked = b.data();
      }
#pragma omp parallel for schedule(static) if (count >= kParallelGrain)
      for (int64_t i = 0; i < count; ++i) masked[i] = y[at + i] > 0.0f ? gy[at + i] : 0.0f;
      gres = masked;
    }
    backward_chunk(c, out_ch, gres, x + f0 * g.image_size(), w, gx ? gx + f0 * g.image_size() : nullptr, gx_fresh,
                   gw, gb);
  });
}

}  // namespace onednn

bool conv_on_onednn(const Geometry& g) { return g.patches() >= kOneDnnMinPatches; }
#endif

// ---- conv2d: image = input x [C, H, W]; columns [C*k*k, OH*OW]; weights [O, C*k*k] ----
Geometry conv_geometry(const Shape& x, const Shape& w, int64_t stride) {
  return Geometry{x[0], x[1], x[2], x[3], w[2], w[3], stride, (x[2] - w[2]) / stride + 1, (x[3] - w[3]) / stride + 1};
}

void conv2d_forward(const Geometry& g, int64_t out_ch, const float* x, const float* w, const float* b, bool relu,
                    float* y) {
#ifdef DENOISE_HAVE_ONEDNN
  if (conv_on_onednn(g)) return onednn::forward(g, out_ch, x, w, b, relu, y);
#endif
  const int64_t chunk = chunk_frames(g), chunks = (g.frames + chunk - 1) / chunk, P = g.patches(), K = g.rows();
#pragma omp parallel for schedule(static)
  for (int64_t c = 0; c < chunks; ++c) {
    const int64_t f0 = c * chunk, nf = std::min(chunk, g.frames - f0), ld = nf * P;
    float* cols = thread_scratch(0, K * ld);
    float* res = thread_scratch(1, out_ch * ld);
    for (int64_t f = 0; f < nf; ++f) im2col(g, x + (f0 + f) * g.image_size(), cols + f * P, ld);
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
#ifdef DENOISE_HAVE_ONEDNN
  if (conv_on_onednn(g))
    return onednn::backward(g, O, c.gy, t.release_grads() ? n.grad : nullptr, c.y, c.relu, c.x, c.w, c.gx,
                            c.gx_fresh, c.gw, c.gb);
#endif
  const int64_t chunk = chunk_frames(g), chunks = (g.frames + chunk - 1) / chunk;
  const int threads = max_threads();
  float* gw_part = c.gw ? t.scratch(threads * O * K) : nullptr;
  float* gb_part = c.gb ? t.scratch(threads * O) : nullptr;
#pragma omp parallel for schedule(static)
  for (int64_t ci = 0; ci < chunks; ++ci) {
    const int tid = thread_id();
    const int64_t f0 = ci * chunk, nf = std::min(chunk, g.frames - f0), ld = nf * P;
    float* gres = thread_scratch(1, O * ld);
    for (int64_t f = 0; f < nf; ++f)
      for (int64_t o = 0; o < O; ++o) {
        const int64_t at = ((f0 + f) * O + o) * P;
        float* dst = gres + o * ld + f * P;
        for (int64_t p = 0; p < P; ++p) dst[p] = !c.relu || c.y[at + p] > 0.0f ? c.gy[at + p] : 0.0f;
      }
    const CMap G(gres, O, ld);
    if (gb_part) Eigen::Map<Eigen::VectorXf>(gb_part + tid * O, O) += G.rowwise().sum();
    float* cols = thread_scratch(0, K * ld);
    if (gw_part) {
      for (int64_t f = 0; f < nf; ++f) im2col(g, c.x + (f0 + f) * g.image_size(), cols + f * P, ld);
      gemm(false, true, O, K, ld, 1.0f, gres, ld, cols, ld, 1.0f, gw_part + tid * O * K, K);
    }
    if (c.gx) {
      gemm(true, false, K, ld, O, 1.0f, c.w, K, gres, ld, 0.0f, cols, ld);
      for (int64_t f = 0; f < nf; ++f) {
        float* gx = c.gx + (f0 + f) * g.image_size();
        if (c.gx_fresh) std::memset(gx, 0, static_cast<size_t>(g.image_size()) * sizeof(float));  // in cache, per thread
        col2im(g, cols + f * P, ld, gx);
      }
    }
  }
  if (gw_part) reduce_partials(gw_part, threads, O * K, c.gw);
  if (gb_part) reduce_partials(gb_part, threads, O, c.gb);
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

Var conv2d(Var x, Var w, Var b, int stride, Activation act) {
  check_conv_args(x, w, b, stride, w.shape()[0], "conv2d");
  const Shape &xs = x.shape(), &ws = w.shape();
  if (xs[1] != ws[1] || xs[2] < ws[2] || xs[3] < ws[3])
    fail(DN_EINVAL, "conv2d: input " + xs.str() + " does not fit weight " + ws.str());
  const Geometry g = conv_geometry(xs, ws, stride);
  const Var y = record_conv(x, w, b, Shape{xs[0], ws[0], g.ph, g.pw}, &conv2d_backward, stride, act);
  conv2d_forward(g, ws[0], x.data(), w.data(), b.valid() ? b.data() : nullptr, act == Activation::relu,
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
