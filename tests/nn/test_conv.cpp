// Conv2d and ConvTranspose2d: shape rules of the 64x64 encoder/decoder, values against direct loops,
// finite-difference gradients with stride, bitwise reproducibility, and the counted FLOPs of products.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <functional>

#include "gradcheck.h"
#include "nn/flops.h"
#include "nn/gemm.h"
#include "nn/modules.h"
#include "nn/threads.h"

using namespace dn;
using namespace dn::nn;
using dn::nn::test::check_gradients;
using dn::nn::test::random_param;
using dn::nn::test::random_tensor;

namespace {

// Direct definitions, in double.
std::vector<double> direct_conv(const Tensor& x, const Tensor& w, const Tensor& b, int s) {
  const auto &xs = x.shape(), &ws = w.shape();
  const int64_t N = xs[0], C = xs[1], H = xs[2], W = xs[3], O = ws[0], K = ws[2];
  const int64_t OH = (H - K) / s + 1, OW = (W - K) / s + 1;
  std::vector<double> y(static_cast<size_t>(N * O * OH * OW));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t o = 0; o < O; ++o)
      for (int64_t i = 0; i < OH; ++i)
        for (int64_t j = 0; j < OW; ++j) {
          double acc = b[o];
          for (int64_t c = 0; c < C; ++c)
            for (int64_t ki = 0; ki < K; ++ki)
              for (int64_t kj = 0; kj < K; ++kj)
                acc += double(x[((n * C + c) * H + i * s + ki) * W + j * s + kj]) * w[((o * C + c) * K + ki) * K + kj];
          y[((n * O + o) * OH + i) * OW + j] = acc;
        }
  return y;
}

std::vector<double> direct_deconv(const Tensor& x, const Tensor& w, const Tensor& b, int s) {
  const auto &xs = x.shape(), &ws = w.shape();
  const int64_t N = xs[0], C = xs[1], H = xs[2], W = xs[3], O = ws[1], K = ws[2];
  const int64_t OH = (H - 1) * s + K, OW = (W - 1) * s + K;
  std::vector<double> y(static_cast<size_t>(N * O * OH * OW));
  for (int64_t n = 0; n < N; ++n)
    for (int64_t o = 0; o < O; ++o)
      for (int64_t p = 0; p < OH * OW; ++p) y[(n * O + o) * OH * OW + p] = b[o];
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t i = 0; i < H; ++i)
        for (int64_t j = 0; j < W; ++j)
          for (int64_t o = 0; o < O; ++o)
            for (int64_t ki = 0; ki < K; ++ki)
              for (int64_t kj = 0; kj < K; ++kj)
                y[((n * O + o) * OH + i * s + ki) * OW + j * s + kj] +=
                    double(x[((n * C + c) * H + i) * W + j]) * w[((c * O + o) * K + ki) * K + kj];
  return y;
}

// Gradients of sum(f(t) * weights) for each parameter, concatenated.
std::vector<float> gradients(const std::vector<Parameter*>& ps, const std::function<Var(Tape&)>& f) {
  for (Parameter* p : ps) p->grad.fill(0.0f);
  Tape t;
  const Var y = f(t);
  Rng rng(99);
  t.backward(sum(y * t.constant(random_tensor(y.shape(), rng))));
  std::vector<float> out;
  for (Parameter* p : ps) out.insert(out.end(), p->grad.span().begin(), p->grad.span().end());
  return out;
}

// The fused ReLU gives the same values and gradients as a separate relu op (itself checked by differences;
// finite differences across the kink of a fused ReLU would be unreliable).
void check_fused_relu_matches(const std::vector<Parameter*>& ps, const std::function<Var(Tape&, Activation)>& f) {
  const auto fused = gradients(ps, [&](Tape& t) { return f(t, Activation::relu); });
  const auto split = gradients(ps, [&](Tape& t) { return relu(f(t, Activation::none)); });
  REQUIRE(fused.size() == split.size());
  for (size_t i = 0; i < fused.size(); ++i) CHECK(fused[i] == doctest::Approx(split[i]).epsilon(1e-5));
}

}  // namespace

TEST_CASE("encoder and decoder shape rules") {
  Rng rng(1);
  Tape t;
  Var e = t.full(Shape{2, 3, 64, 64}, 0.1f);
  const int64_t enc_sizes[] = {31, 14, 6, 2};
  const int64_t channels[] = {3, 32, 64, 128, 256};
  for (int i = 0; i < 4; ++i) {
    const Conv2d conv(channels[i], channels[i + 1], 4, 2, rng);
    e = conv(e, Activation::relu);
    CHECK(e.shape() == Shape{2, channels[i + 1], enc_sizes[i], enc_sizes[i]});
  }
  Var d = t.full(Shape{2, 1024, 1, 1}, 0.1f);
  const int64_t dec_sizes[] = {5, 13, 30, 64};
  const int64_t dec_channels[] = {1024, 128, 64, 32, 3};
  const int64_t kernels[] = {5, 5, 6, 6};
  for (int i = 0; i < 4; ++i) {
    const ConvTranspose2d deconv(dec_channels[i], dec_channels[i + 1], kernels[i], 2, rng);
    d = deconv(d, i < 3 ? Activation::relu : Activation::none);
    CHECK(d.shape() == Shape{2, dec_channels[i + 1], dec_sizes[i], dec_sizes[i]});
  }
}

TEST_CASE("conv2d and conv_transpose2d values match direct loops") {
  Rng rng(2);
  // Many frames, so the chunked/threaded path runs with several chunks.
  const Tensor x = random_tensor(Shape{70, 3, 9, 9}, rng), w = random_tensor(Shape{4, 3, 3, 3}, rng);
  const Tensor b = random_tensor(Shape{4}, rng);
  Tape t;
  const Var y = conv2d(t.constant(x), t.constant(w), t.constant(b), 2);
  CHECK(y.shape() == Shape{70, 4, 4, 4});
  const auto ref = direct_conv(x, w, b, 2);
  double err = 0.0;
  for (size_t i = 0; i < ref.size(); ++i) err = std::max(err, std::abs(ref[i] - y.data()[i]));
  CHECK(err < 1e-5);

  const Tensor xd = random_tensor(Shape{30, 4, 3, 3}, rng), wd = random_tensor(Shape{4, 2, 4, 4}, rng);
  const Tensor bd = random_tensor(Shape{2}, rng);
  const Var yd = conv_transpose2d(t.constant(xd), t.constant(wd), t.constant(bd), 2, Activation::relu);
  CHECK(yd.shape() == Shape{30, 2, 8, 8});
  const auto refd = direct_deconv(xd, wd, bd, 2);
  err = 0.0;
  for (size_t i = 0; i < refd.size(); ++i) err = std::max(err, std::abs(std::max(refd[i], 0.0) - yd.data()[i]));
  CHECK(err < 1e-5);
}

TEST_CASE("conv2d gradients with stride, bias and fused ReLU") {
  Rng rng(3);
  auto x = random_param(Shape{2, 2, 7, 7}, rng, -1, 1, "x");
  auto w = random_param(Shape{3, 2, 3, 3}, rng, -0.5, 0.5, "w");
  auto b = random_param(Shape{3}, rng, -0.5, 0.5, "b");
  const std::vector<Parameter*> all{x.get(), w.get(), b.get()};
  check_gradients(all, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 2); });
  check_gradients(all, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 1); });
  check_fused_relu_matches(all, [&](Tape& t, Activation act) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 2, act); });
  auto w4 = random_param(Shape{2, 2, 4, 4}, rng, -0.5, 0.5, "w4");
  check_gradients({x.get(), w4.get()}, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w4), Var{}, 3); });
}

// Values, every gradient, the fused ReLU, gradients added into a buffer that already holds some, frozen
// weights, on 1 and 2 threads and at two output sizes (25 and 9 positions; a oneDNN lowering tried in
// session 18 split there).
TEST_CASE("conv2d on 1 and 2 threads at two output sizes: values, gradients, accumulation and frozen weights") {
  Rng rng(31);
  for (const int threads : {1, 2})
  for (const int size : {12, 9}) {  // 5 x 5 output positions, then 3 x 3
    set_num_threads(threads);
    CAPTURE(threads);
    CAPTURE(size);
    const Tensor xv = random_tensor(Shape{3, 5, size, size}, rng), wv = random_tensor(Shape{6, 5, 4, 4}, rng);
    const Tensor bv = random_tensor(Shape{6}, rng);
    Tape t;
    const Var y = conv2d(t.constant(xv), t.constant(wv), t.constant(bv), 2);
    const auto ref = direct_conv(xv, wv, bv, 2);
    double err = 0.0;
    for (size_t i = 0; i < ref.size(); ++i) err = std::max(err, std::abs(ref[i] - y.data()[i]));
    CHECK(err < 1e-5);

    auto x = random_param(Shape{2, 5, size, size}, rng, -1, 1, "x");
    auto w = random_param(Shape{6, 5, 4, 4}, rng, -0.5, 0.5, "w");
    auto b = random_param(Shape{6}, rng, -0.5, 0.5, "b");
    const std::vector<Parameter*> all{x.get(), w.get(), b.get()};
    check_gradients(all, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 2); });
    check_gradients({x.get(), w.get()}, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), Var{}, 2); });
    check_fused_relu_matches(all, [&](Tape& t, Activation act) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 2, act); });
    // An intermediate input (a fresh gradient buffer) read by two convolutions: the second adds to the first.
    const auto twice = [&](Tape& t, bool fused_relu) {
      const Var h = tanh(t.param(*x));
      const Var second = fused_relu ? conv2d(h, t.param(*w), Var{}, 2, Activation::relu) : relu(conv2d(h, t.param(*w), Var{}, 2));
      return conv2d(h, t.param(*w), t.param(*b), 2) + second;
    };
    check_gradients(all, [&](Tape& t) {
      const Var h = tanh(t.param(*x));
      return conv2d(h, t.param(*w), t.param(*b), 2) + conv2d(h, t.param(*w), Var{}, 2);
    });
    const auto fused = gradients(all, [&](Tape& t) { return twice(t, true); });
    const auto split = gradients(all, [&](Tape& t) { return twice(t, false); });
    for (size_t i = 0; i < fused.size(); ++i) CHECK(fused[i] == doctest::Approx(split[i]).epsilon(1e-5));
    // Frozen weights: the bias and the input still get their gradients, the weights none.
    const auto free = gradients(all, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 2); });
    std::vector<float> frozen;
    {
      const std::vector<Parameter*> weights{w.get()};
      FreezeGuard guard(weights);
      frozen = gradients(all, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), 2); });
    }
    const size_t nx = x->value.span().size(), nw = w->value.span().size();
    for (size_t i = 0; i < free.size(); ++i) {
      if (i >= nx && i < nx + nw)
        CHECK(frozen[i] == 0.0f);
      else
        CHECK(frozen[i] == doctest::Approx(free[i]).epsilon(1e-6));
    }
  }
}

// input_scale (pixels / 255 read inside im2col) gives the bits of a conv of the scaled input: values and
// every gradient, strides 1 and 2, with and without ReLU, chunks of one frame (the GEMM writes the output
// in place; without ReLU its gradient is the backward GEMMs' operand) and of several; finite differences.
TEST_CASE("conv2d input_scale: the same bits as a conv of the scaled input, and gradients") {
  Rng rng(35);
  for (const int threads : {1, 2})
    for (const int64_t size : {7, 60})  // 60: one frame per chunk at stride 1 and 2; 7: all frames in one
      for (const int stride : {1, 2})
        for (const Activation act : {Activation::none, Activation::relu}) {
          set_num_threads(threads);
          CAPTURE(threads);
          CAPTURE(size);
          CAPTURE(stride);
          auto x = random_param(Shape{3, 9, size, size}, rng, 0, 255, "x");
          auto w = random_param(Shape{8, 9, 3, 3}, rng, -0.5, 0.5, "w");
          auto b = random_param(Shape{8}, rng, -0.5, 0.5, "b");
          const std::vector<Parameter*> all{x.get(), w.get(), b.get()};
          const float scale = 1.0f / 255.0f;
          const auto fused = gradients(all, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), stride, act, scale); });
          const auto plain = gradients(all, [&](Tape& t) { return conv2d(t.param(*x) * scale, t.param(*w), t.param(*b), stride, act); });
          CHECK(fused == plain);
          Tape t;
          const Var a = conv2d(t.param(*x), t.param(*w), t.param(*b), stride, act, scale);
          const Var c = conv2d(t.param(*x) * scale, t.param(*w), t.param(*b), stride, act);
          CHECK(std::memcmp(a.data(), c.data(), static_cast<size_t>(a.numel()) * sizeof(float)) == 0);
        }
  set_num_threads(1);
  auto x = random_param(Shape{2, 2, 7, 7}, rng, -1, 1, "x");
  auto w = random_param(Shape{3, 2, 3, 3}, rng, -0.5, 0.5, "w");
  auto b = random_param(Shape{3}, rng, -0.5, 0.5, "b");
  for (const int stride : {1, 2}) {
    check_gradients({x.get(), w.get(), b.get()}, [&](Tape& t) { return conv2d(t.param(*x), t.param(*w), t.param(*b), stride, Activation::none, 0.5f); });
    // the input's gradient added to one already there
    check_gradients({x.get()}, [&](Tape& t) {
      const Var px = t.param(*x);
      return sum(conv2d(px, t.param(*w), t.param(*b), stride, Activation::none, 3.0f)) + sum(px * px);
    });
  }
}

// A batch of several frame chunks (36x36 inputs: 11 frames per im2col chunk, 7 chunks) gets the gradients
// of its two halves together, on 1 and 2 threads (per-thread weight-gradient partials summed in order).
TEST_CASE("conv2d gradients of a long batch equal the sums over its parts") {
  for (const int threads : {1, 2}) {
  set_num_threads(threads);
  CAPTURE(threads);
  Rng rng(32);
  auto x = random_param(Shape{70, 5, 36, 36}, rng, -1, 1, "x");
  auto w = random_param(Shape{6, 5, 4, 4}, rng, -0.5, 0.5, "w");
  auto b = random_param(Shape{6}, rng, -0.5, 0.5, "b");
  const Tensor weights = random_tensor(Shape{70, 6, 17, 17}, rng);
  const auto grads = [&](int64_t f0, int64_t frames) {
    w->grad.fill(0.0f);
    b->grad.fill(0.0f);
    x->grad.fill(0.0f);
    Tape t;
    const Var xs = slice(t.param(*x), 0, f0, frames);
    const Var y = conv2d(xs, t.param(*w), t.param(*b), 2, Activation::relu);
    t.backward(sum(y * slice(t.constant(weights), 0, f0, frames)));
    std::vector<float> out(w->grad.span().begin(), w->grad.span().end());
    out.insert(out.end(), b->grad.span().begin(), b->grad.span().end());
    out.insert(out.end(), x->grad.span().begin(), x->grad.span().end());
    return out;
  };
  const auto whole = grads(0, 70), first = grads(0, 35), second = grads(35, 35);
  double worst = 0.0, scale = 0.0;
  for (size_t i = 0; i < whole.size(); ++i) {
    worst = std::max(worst, std::abs(double(whole[i]) - first[i] - second[i]));
    scale = std::max(scale, std::abs(double(whole[i])));
  }
  CHECK(scale > 0.1);
  CHECK(worst < 1e-5 * scale);
  }
}

// The chunks go to the threads dynamically and the weight gradients are summed per slot (fixed chunk
// ranges) and combined in slot order: repeated runs on 2 threads give the same bits, with one-frame chunks
// (40x40 inputs, 3x3 kernels, 16 channels: 40 chunks, several per slot).
TEST_CASE("conv2d on 2 threads: the same bits on every run with many chunks per slot") {
  set_num_threads(2);
  Rng rng(33);
  auto x = random_param(Shape{40, 16, 40, 40}, rng, -1, 1, "x");
  auto w = random_param(Shape{16, 16, 3, 3}, rng, -0.5, 0.5, "w");
  auto b = random_param(Shape{16}, rng, -0.5, 0.5, "b");
  const Tensor weights = random_tensor(Shape{40, 16, 38, 38}, rng);
  const auto run = [&] {
    w->grad.fill(0.0f);
    b->grad.fill(0.0f);
    x->grad.fill(0.0f);
    Tape t;
    const Var y = conv2d(t.param(*x), t.param(*w), t.param(*b), 1, Activation::relu);
    t.backward(sum(y * t.constant(weights)));
    std::vector<float> out(y.data(), y.data() + y.numel());
    for (const Parameter* p : {w.get(), b.get(), x.get()}) out.insert(out.end(), p->grad.span().begin(), p->grad.span().end());
    return out;
  };
  const std::vector<float> first = run();
  for (int r = 0; r < 4; ++r) {
    const std::vector<float> again = run();
    REQUIRE(again.size() == first.size());
    CHECK(std::memcmp(again.data(), first.data(), first.size() * sizeof(float)) == 0);
  }
  set_num_threads(1);
}

TEST_CASE("conv_transpose2d gradients with stride, bias and fused ReLU") {
  Rng rng(4);
  auto x = random_param(Shape{2, 3, 3, 3}, rng, -1, 1, "x");
  auto w = random_param(Shape{3, 2, 4, 4}, rng, -0.5, 0.5, "w");
  auto b = random_param(Shape{2}, rng, -0.5, 0.5, "b");
  const std::vector<Parameter*> all{x.get(), w.get(), b.get()};
  check_gradients(all, [&](Tape& t) { return conv_transpose2d(t.param(*x), t.param(*w), t.param(*b), 2); });
  check_gradients(all, [&](Tape& t) { return conv_transpose2d(t.param(*x), t.param(*w), t.param(*b), 3); });
  check_fused_relu_matches(
      all, [&](Tape& t, Activation act) { return conv_transpose2d(t.param(*x), t.param(*w), t.param(*b), 2, act); });
  auto w5 = random_param(Shape{3, 2, 5, 5}, rng, -0.5, 0.5, "w5");
  auto x1 = random_param(Shape{2, 3, 1, 1}, rng, -1, 1, "x1");  // the decoder's 1x1 start
  check_gradients({x1.get(), w5.get()}, [&](Tape& t) { return conv_transpose2d(t.param(*x1), t.param(*w5), Var{}, 2); });
}

TEST_CASE("conv, deconv, linear and GRU forward+backward are bitwise reproducible") {
  for (const int threads : {1, 2}) {
  set_num_threads(threads);
  Rng rng(5);
  const Conv2d conv(3, 8, 4, 2, rng);
  const ConvTranspose2d deconv(8, 3, 4, 2, rng);
  const Linear head(8 * 7 * 7, 16, rng);
  const GRUCell cell(16, 16, rng);
  const Tensor obs = random_tensor(Shape{48, 3, 16, 16}, rng);
  const auto run = [&] {
    std::vector<Parameter*> params = conv.parameters();
    for (const Module* m : std::initializer_list<const Module*>{&deconv, &head, &cell})
      for (Parameter* p : m->parameters()) params.push_back(p);
    for (Parameter* p : params) p->grad.fill(0.0f);
    Tape t;
    const Var o = t.constant(obs);
    const Var e = conv(o, Activation::relu);
    const Var rec = deconv(e);
    const Var f = head(reshape(e, Shape{48, 8 * 7 * 7}));
    const Var h = cell(f, cell(f, tanh(f)));
    t.backward(sum(square(slice(rec, 2, 0, 14) - slice(o, 2, 0, 14))) + mean(square(h)));
    std::vector<float> bytes;
    for (Parameter* p : params) bytes.insert(bytes.end(), p->grad.span().begin(), p->grad.span().end());
    return bytes;
  };
  const auto a = run(), b = run();
  REQUIRE(a.size() == b.size());
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  double norm = 0.0;
  for (float v : a) norm += v * v;
  CHECK(norm > 0.0);
  }
}

TEST_CASE("GemmThreads serialises only small products, only in its scope") {
  set_num_threads(2);
  const int before = num_threads();
  {
    const GemmThreads small(8, 8, 8);
    CHECK(num_threads() == (before > 1 ? 1 : before));
  }
  CHECK(num_threads() == before);
  {
    const GemmThreads large(1024, 1024, 1024);
    CHECK(num_threads() == before);
  }
  CHECK(num_threads() == before);
}

TEST_CASE("deconv with fused ReLU and threaded linear layers are bitwise reproducible") {
  set_num_threads(2);
  Rng rng(11);
  const ConvTranspose2d deconv(16, 8, 5, 2, rng);
  const Linear wide(256, 512, rng), narrow(512, 16 * 2 * 2, rng);
  const Tensor in = random_tensor(Shape{96, 256}, rng);
  const auto run = [&] {
    std::vector<Parameter*> params = deconv.parameters();
    for (const Module* m : std::initializer_list<const Module*>{&wide, &narrow})
      for (Parameter* p : m->parameters()) params.push_back(p);
    for (Parameter* p : params) p->grad.fill(0.0f);
    Tape t;
    // 96 x 256 x 512 multiply-adds: above kParallelGemmWork, so Eigen splits it over the threads
    const Var h = relu(wide(t.constant(in)));
    const Var d = deconv(reshape(narrow(h), Shape{96, 16, 2, 2}), Activation::relu);
    t.backward(mean(square(d)));
    std::vector<float> bytes;
    for (Parameter* p : params) bytes.insert(bytes.end(), p->grad.span().begin(), p->grad.span().end());
    return bytes;
  };
  const auto a = run(), b = run();
  REQUIRE(a.size() == b.size());
  CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

TEST_CASE("flops: every matrix product adds 2*m*n*k from its shapes, forward and for each gradient it makes") {
  Rng rng(derive_seed(7, 7));
  Tape t;
  // Linear [5, 3] x [4, 3]^T: forward 2*5*3*4; backward the input and the weight gradient, the same each.
  auto w = random_param(Shape{4, 3}, rng), b = random_param(Shape{4}, rng), xp = random_param(Shape{5, 3}, rng);
  Var x = t.param(*xp);
  double before = gemm_flops();
  Var y = linear(x, t.param(*w), t.param(*b));
  CHECK(gemm_flops() - before == 2.0 * 5 * 3 * 4);
  before = gemm_flops();
  t.backward(sum(y));
  CHECK(gemm_flops() - before == 2 * 2.0 * 5 * 3 * 4);
  // A constant input has no gradient: only the weight's product runs.
  t.clear();
  y = linear(t.constant(random_tensor(Shape{5, 3}, rng)), t.param(*w), t.param(*b));
  before = gemm_flops();
  t.backward(sum(y));
  CHECK(gemm_flops() - before == 2.0 * 5 * 3 * 4);

  // conv2d: 2 frames of [3, 8, 8], 4 filters 3x3, stride 1: output 6x6; the GEMM is [4, 27] x [27, 2*36].
  t.clear();
  auto cw = random_param(Shape{4, 3, 3, 3}, rng), cb = random_param(Shape{4}, rng);
  before = gemm_flops();
  Var c = conv2d(t.constant(random_tensor(Shape{2, 3, 8, 8}, rng)), t.param(*cw), t.param(*cb), 1);
  CHECK(gemm_flops() - before == 2.0 * 4 * 27 * 72);
  // Transposed: [2, 4, 6, 6] to 3 channels with 3x3 kernels: columns [27, 2*36] = [27, 4] x [4, 72].
  auto dw = random_param(Shape{4, 3, 3, 3}, rng), db = random_param(Shape{3}, rng);
  before = gemm_flops();
  Var d = conv_transpose2d(c, t.param(*dw), t.param(*db), 1);
  CHECK(gemm_flops() - before == 2.0 * 27 * 4 * 72);
  before = gemm_flops();
  t.backward(sum(d));
  // deconv: weight and input gradients; conv: the weight gradient only (its input is a constant).
  CHECK(gemm_flops() - before == 2 * 2.0 * 27 * 4 * 72 + 2.0 * 4 * 27 * 72);
}

TEST_CASE("gemm: every transpose case with alpha, beta and row strides matches a triple loop") {
  const int64_t m = 5, n = 7, k = 3, pad = 2;  // C's rows are strided (ldc = n + pad)
  for (const bool ta : {false, true})
    for (const bool tb : {false, true}) {
      std::vector<float> a(m * k), b(k * n), c(m * (n + pad), 1.0f);
      for (size_t i = 0; i < a.size(); ++i) a[i] = 0.1f * static_cast<float>(i) - 0.3f;
      for (size_t i = 0; i < b.size(); ++i) b[i] = 0.05f * static_cast<float>(i) + 0.2f;
      gemm(ta, tb, m, n, k, 2.0f, a.data(), ta ? m : k, b.data(), tb ? k : n, 0.5f, c.data(), n + pad);
      INFO("backend " << gemm_backend() << ", transposes " << ta << tb);
      for (int64_t i = 0; i < m; ++i) {
        for (int64_t j = 0; j < n; ++j) {
          double s = 0;
          for (int64_t p = 0; p < k; ++p) s += double(ta ? a[p * m + i] : a[i * k + p]) * (tb ? b[j * k + p] : b[p * n + j]);
          CHECK(c[i * (n + pad) + j] == doctest::Approx(2.0 * s + 0.5).epsilon(1e-6));
        }
        for (int64_t j = n; j < n + pad; ++j) CHECK(c[i * (n + pad) + j] == 1.0f);  // the padding is untouched
      }
    }
}

TEST_CASE("fresh gradient buffers: a value consumed by several ops gets the sum of their gradients") {
  // Tape::grad_of(id, &fresh) lets the first op to reach a gradient write it instead of zeroing and adding;
  // here every intermediate feeds several ops, so both the written and the added paths are checked.
  Rng rng(11);
  auto X = random_param(Shape{2, 3, 6, 6}, rng, -1, 1, "X");
  auto w = random_param(Shape{4, 3, 2, 2}, rng, -0.5, 0.5, "w");
  auto D = random_param(Shape{2, 4, 3, 3}, rng, -1, 1, "D");
  auto wd = random_param(Shape{4, 3, 3, 3}, rng, -0.5, 0.5, "wd");
  auto M = random_param(Shape{4, 6}, rng, -1, 1, "M");
  auto W = random_param(Shape{5, 6}, rng, -0.5, 0.5, "W");
  auto wih = random_param(Shape{18, 6}, rng, -0.5, 0.5, "wih");
  auto whh = random_param(Shape{18, 6}, rng, -0.5, 0.5, "whh");
  auto bih = random_param(Shape{18}, rng, -0.5, 0.5, "bih");
  auto bhh = random_param(Shape{18}, rng, -0.5, 0.5, "bhh");
  const Tensor target = random_tensor(Shape{2, 3, 6, 6}, rng);
  std::vector<Parameter*> all{X.get(), w.get(), D.get(), wd.get(), M.get(), W.get(), wih.get(), whh.get()};
  check_gradients(all, [&](Tape& t) {
    const Var a = tanh(t.param(*X));  // consumed by conv (relu fused), mul(a, a), squared_distance, exp
    const Var d = tanh(t.param(*D));  // consumed by two transposed convs
    const Var m = tanh(t.param(*M));  // consumed by linear, matmul, gru (as x and h) and relu
    Var loss = sum(conv2d(a, t.param(*w), Var{}, 2, Activation::relu));
    loss = add(loss, sum(mul(a, a)));
    loss = add(loss, squared_distance(a, t.constant(target)));
    loss = add(loss, sum(exp(a)));
    loss = add(loss, sum(conv_transpose2d(d, t.param(*wd), Var{}, 2)));
    loss = add(loss, sum(square(conv_transpose2d(d, t.param(*wd), Var{}, 1))));
    loss = add(loss, sum(linear(m, t.param(*W), Var{}, Activation::elu)));
    loss = add(loss, sum(square(matmul(m, reshape(m, Shape{6, 4})))));
    loss = add(loss, sum(gru_cell(m, m, t.param(*wih), t.param(*whh), t.param(*bih), t.param(*bhh))));
    return add(loss, sum(relu(m)));
  });
}
