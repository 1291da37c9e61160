// The Alignment + Uniformity contrastive encoder (lib/regress/align_uniform.h): its losses on hand values
// and finite differences, the STL-10 view augmentations by pixel, and a tiny pretraining whose encoder run
// the regression fine-tunes.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <unistd.h>

#include "core/error.h"
#include "nn/gradcheck.h"
#include "regress/align_uniform.h"
#include "regress/contrastive_augment.h"
#include "regress/regress.h"
#include "tests/common/status_of.h"

namespace fs = std::filesystem;
using namespace dn::analysis;
using dn::nn::Shape;
using dn::nn::Tape;
using dn::nn::Tensor;
using dn::nn::Var;
using dn::test::status_of;

namespace {

Var constant(Tape& t, const Shape& s, std::vector<float> v) { return t.constant(s, std::move(v)); }

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& tag)
      : path(fs::temp_directory_path() / ("denoise_align_uniform_" + tag + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

PretrainOptions tiny(const std::string& out) {
  PretrainOptions o;
  o.env_id = "reacher_easy";
  o.preset = "debug";
  o.out_dir = out;
  o.samples = 96;
  o.steps = 40;
  o.batch = 16;
  o.log_every = 10;  // lr: the default, 0.12 x 16 / 256 = 0.0075
  o.seed = 5;
  return o;
}

}  // namespace

TEST_CASE("align_uniform: the losses on hand values") {
  Tape t;
  // unit rows (1, 0), (0, 1), (-1, 0): squared distances 2 (0-1), 4 (0-2), 2 (1-2)
  const Var f = constant(t, Shape{3, 2}, {1, 0, 0, 1, -1, 0});
  CHECK(uniform_loss(f).item() == doctest::Approx(std::log((2 * std::exp(-4.0) + std::exp(-8.0)) / 3)).epsilon(1e-6));
  CHECK(uniform_loss(f, 1.0f).item() == doctest::Approx(std::log((2 * std::exp(-2.0) + std::exp(-4.0)) / 3)).epsilon(1e-6));
  // two identical rows: every pair at distance 0, log 1
  CHECK(uniform_loss(constant(t, Shape{2, 2}, {0.6f, 0.8f, 0.6f, 0.8f})).item() == doctest::Approx(0.0).epsilon(1e-6));
  // align: mean over rows of the squared distance: (2 + 0) / 2
  const Var x = constant(t, Shape{2, 2}, {1, 0, 0, 1});
  const Var y = constant(t, Shape{2, 2}, {0, 1, 0, 1});
  CHECK(align_loss(x, y).item() == doctest::Approx(1.0));
  // normalize: (3, 4) -> (0.6, 0.8); a zero row stays zero (divided by 1e-12, not 0)
  const Var n = l2_normalize_rows(constant(t, Shape{2, 2}, {3, 4, 0, 0}));
  CHECK(n.data()[0] == doctest::Approx(0.6));
  CHECK(n.data()[1] == doctest::Approx(0.8));
  CHECK(n.data()[2] == 0.0f);
  CHECK(n.data()[3] == 0.0f);
  CHECK_THROWS_AS(uniform_loss(constant(t, Shape{1, 2}, {1, 0})), dn::Error);
}

TEST_CASE("align_uniform: gradients of the losses through the normalisation match finite differences") {
  dn::Rng rng(3);
  auto a = dn::nn::test::random_param(Shape{5, 4}, rng, -1.0, 1.0, "a");
  auto b = dn::nn::test::random_param(Shape{5, 4}, rng, -1.0, 1.0, "b");
  // the recipe's total on normalised rows, and each term alone
  CHECK(dn::nn::test::check_gradients({a.get(), b.get()}, [&](Tape& t) {
          const Var fx = l2_normalize_rows(t.param(*a)), fy = l2_normalize_rows(t.param(*b));
          return align_loss(fx, fy) + (uniform_loss(fx) + uniform_loss(fy)) * 0.5f;
        }) == 0);
  CHECK(dn::nn::test::check_gradients({a.get()}, [&](Tape& t) { return uniform_loss(t.param(*a), 2.0f); },
                                      {.eps = 1e-3, .rtol = 1e-2, .atol = 1e-3}) == 0);
  CHECK(dn::nn::test::check_gradients({a.get(), b.get()}, [&](Tape& t) { return align_loss(t.param(*a), t.param(*b)); }) == 0);
  CHECK(dn::nn::test::check_gradients({a.get()}, [&](Tape& t) { return l2_normalize_rows(t.param(*a)); }) == 0);
}

TEST_CASE("align_uniform: crop boxes follow torchvision's RandomResizedCrop.get_params") {
  dn::Rng rng(11);
  ViewAugmentation whole;
  whole.scale_min = whole.scale_max = 1.0;
  whole.ratio_min = whole.ratio_max = 1.0;
  const CropBox full = random_resized_crop_box(64, 64, whole, rng);
  CHECK((full.top == 0 && full.left == 0 && full.height == 64 && full.width == 64));
  ViewAugmentation quarter = whole;
  quarter.scale_min = quarter.scale_max = 0.25;
  for (int i = 0; i < 50; ++i) {
    const CropBox c = random_resized_crop_box(64, 64, quarter, rng);
    CHECK((c.height == 32 && c.width == 32));
    CHECK((c.top >= 0 && c.top <= 32 && c.left >= 0 && c.left <= 32));
  }
  // the default ranges: boxes inside the image, with area fractions within [0.08, 1] (up to rounding)
  const ViewAugmentation stl;
  for (int i = 0; i < 200; ++i) {
    const CropBox c = random_resized_crop_box(96, 96, stl, rng);
    CHECK((c.top >= 0 && c.left >= 0 && c.top + c.height <= 96 && c.left + c.width <= 96));
    const double area = double(c.height) * c.width / (96.0 * 96.0);
    CHECK((area > 0.07 && area <= 1.0));
  }
  // no box fits in 10 tries (an area above the image's): the centre crop at the nearest allowed aspect
  ViewAugmentation too_big = whole;
  too_big.scale_min = too_big.scale_max = 2.0;
  too_big.ratio_min = 0.5;
  too_big.ratio_max = 0.75;  // the square image is wider than 3/4: width = round(40 * 0.75) = 30
  const CropBox centre = random_resized_crop_box(40, 40, too_big, rng);
  CHECK((centre.height == 40 && centre.width == 30 && centre.top == 0 && centre.left == 5));
}

TEST_CASE("align_uniform: colour adjustments, flip and grayscale by pixel") {
  std::vector<float> p{0.5f, 0.2f, 0.9f};
  adjust_brightness(p.data(), 1, 1.4f);
  CHECK(p[0] == doctest::Approx(0.7));
  CHECK(p[1] == doctest::Approx(0.28));
  CHECK(p[2] == 1.0f);  // clamped
  // contrast blends with the grey mean of the image: two pixels, black and white (grey 0.9999: the weights'
  // sum), mean 0.49995
  std::vector<float> two{0, 0, 0, 1, 1, 1};
  adjust_contrast(two.data(), 2, 0.5f);
  CHECK(two[0] == doctest::Approx(0.5 * 0.49995).epsilon(1e-6));
  CHECK(two[3] == doctest::Approx(0.5 + 0.5 * 0.49995).epsilon(1e-6));
  // saturation 0: the grey value in every channel
  std::vector<float> s{1, 0, 0};
  adjust_saturation(s.data(), 1, 0.0f);
  for (float v : s) CHECK(v == doctest::Approx(0.2989));
  // hue: red shifted by a third of a turn is green, by a half cyan
  std::vector<float> red{1, 0, 0}, red2{1, 0, 0};
  adjust_hue(red.data(), 1, 1.0f / 3.0f);
  CHECK(red[0] == doctest::Approx(0.0).epsilon(1e-5));
  CHECK(red[1] == doctest::Approx(1.0).epsilon(1e-5));
  CHECK(red[2] == doctest::Approx(0.0).epsilon(1e-5));
  adjust_hue(red2.data(), 1, -0.5f);
  CHECK(red2[0] == doctest::Approx(0.0).epsilon(1e-5));
  CHECK(red2[1] == doctest::Approx(1.0).epsilon(1e-5));
  CHECK(red2[2] == doctest::Approx(1.0).epsilon(1e-5));
  std::vector<float> g{0.2f, 0.4f, 0.6f};
  to_grayscale(g.data(), 1);
  const double grey = 0.2989 * 0.2 + 0.587 * 0.4 + 0.114 * 0.6;
  for (float v : g) CHECK(v == doctest::Approx(grey));

  // A whole view with every augmentation off is the frame in the encoder's range; with the flip on it is
  // mirrored; with grayscale on every channel holds the grey value.
  const int S = 8;
  std::vector<uint8_t> frame(S * S * 3);
  for (size_t i = 0; i < frame.size(); ++i) frame[i] = static_cast<uint8_t>((i * 37) % 256);
  ViewAugmentation off;
  off.scale_min = off.scale_max = 1.0;
  off.ratio_min = off.ratio_max = 1.0;
  off.flip_probability = 0.0;
  off.brightness = off.contrast = off.saturation = off.hue = 0.0;
  off.grayscale_probability = 0.0;
  std::vector<float> out(3 * S * S), flipped(3 * S * S), grey_view(3 * S * S);
  dn::Rng r1(1);
  augment_view(frame.data(), S, off, r1, out.data());
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x)
      for (int c = 0; c < 3; ++c)
        CHECK(out[(c * S + y) * S + x] == doctest::Approx(frame[(y * S + x) * 3 + c] / 255.0 - 0.5).epsilon(1e-6));
  ViewAugmentation flip = off;
  flip.flip_probability = 1.0;
  augment_view(frame.data(), S, flip, r1, flipped.data());
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x)
      for (int c = 0; c < 3; ++c) CHECK(flipped[(c * S + y) * S + x] == out[(c * S + y) * S + (S - 1 - x)]);
  ViewAugmentation grey_only = off;
  grey_only.grayscale_probability = 1.0;
  augment_view(frame.data(), S, grey_only, r1, grey_view.data());
  for (int i = 0; i < S * S; ++i) {
    const double want = 0.2989 * (out[i] + 0.5) + 0.587 * (out[S * S + i] + 0.5) + 0.114 * (out[2 * S * S + i] + 0.5) - 0.5;
    for (int c = 0; c < 3; ++c) CHECK(grey_view[c * S * S + i] == doctest::Approx(want).epsilon(1e-5));
  }
  // the default augmentation changes the view and is a function of the stream
  std::vector<float> v1(3 * S * S), v2(3 * S * S);
  dn::Rng a(9), b(9);
  augment_view(frame.data(), S, ViewAugmentation{}, a, v1.data());
  augment_view(frame.data(), S, ViewAugmentation{}, b, v2.data());
  CHECK(v1 == v2);
  CHECK(v1 != out);
}

TEST_CASE("align_uniform: without augmentations (identical views) the features spread: uniformity falls, alignment stays 0") {
  TempDir dir("plain");
  PretrainOptions o = tiny(dir.path.string());
  ViewAugmentation& a = o.augmentation;
  a.scale_min = a.scale_max = a.ratio_min = a.ratio_max = 1.0;
  a.flip_probability = a.grayscale_probability = 0.0;
  a.brightness = a.contrast = a.saturation = a.hue = 0.0;
  const PretrainResult r = run_pretrain(o);
  for (const PretrainPoint& p : r.curve) CHECK(p.align == doctest::Approx(0.0));
  MESSAGE(r.curve.front().uniform, " ", r.curve.back().uniform);
  CHECK(r.curve.back().uniform < r.curve.front().uniform - 0.3);
}

TEST_CASE("align_uniform: a tiny pretraining spreads the features, writes an encoder run, and regress fine-tunes it") {
  TempDir dir("run"), again("again");
  const PretrainResult r = run_pretrain(tiny(dir.path.string()));
  REQUIRE(r.curve.size() == 4);
  CHECK(r.curve.back().step == 40);
  CHECK(r.frames == 96);
  CHECK(r.image_size == 64);
  CHECK(r.lr == doctest::Approx(0.0075));
  for (const PretrainPoint& p : r.curve) {
    CHECK(std::isfinite(p.loss));
    CHECK(p.loss == doctest::Approx(p.align + p.uniform).epsilon(1e-6));
    CHECK(p.uniform <= 1e-6);  // log of a mean of values <= 1
    CHECK(p.uniform >= -4.0 - 1e-6);
  }
  MESSAGE(r.curve.front().loss, " ", r.curve.back().loss);
  CHECK(r.curve.back().loss < r.curve.front().loss - 0.2);
  // the lr schedule: x 0.1 from step 31 (155/200 of 40), again from 34 and from 37
  CHECK(r.curve.back().lr == doctest::Approx(0.0075e-3));
  CHECK(r.curve[2].lr == doctest::Approx(0.0075));
  REQUIRE(is_encoder_run(dir.path.string()));
  CHECK(fs::exists(dir.path / "pretrain.json"));
  CHECK(!fs::exists(dir.path / "encoder.safetensors.partial"));
  const EncoderRun run = load_encoder_run(dir.path.string());
  CHECK(run.method == "align_uniform");
  CHECK(run.env_id == "reacher_easy");
  CHECK(run.architecture.image_size == 64);
  CHECK(run.architecture.cnn_depth == r.architecture.cnn_depth);
  CHECK(run.content.tensors.count("projection.out.weight") == 1);

  // Same seed, same thread count: the same bytes.
  run_pretrain(tiny(again.path.string()));
  CHECK(slurp((dir.path / "encoder.safetensors").string()) == slurp((again.path / "encoder.safetensors").string()));

  // An existing encoder run is never overwritten.
  CHECK(status_of([&] { run_pretrain(tiny(dir.path.string())); }) == DN_EINVAL);
  PretrainOptions bad = tiny((dir.path / "other").string());
  bad.method = "simclr";
  CHECK(status_of([&] { run_pretrain(bad); }) == DN_EINVAL);
  bad = tiny((dir.path / "other").string());
  bad.batch = 1;
  CHECK(status_of([&] { run_pretrain(bad); }) == DN_EINVAL);
  bad = tiny((dir.path / "other").string());
  bad.env_id = "no_such_env";
  CHECK(status_of([&] { run_pretrain(bad); }) == DN_ENOTFOUND);
  CHECK(!is_encoder_run((dir.path / "other").string()));

  // The regression starts from the run's encoder weights, exactly.
  RegressOptions ro;
  ro.env_id = "reacher_easy";
  ro.label_dims = 2;
  ro.encoder_run = dir.path.string();
  const auto net = make_regression_net(ro, nullptr, 64, &run);
  for (const dn::nn::Parameter* p : net->encoder()->parameters()) {
    REQUIRE(run.content.tensors.count(p->name) == 1);
    const Tensor& want = run.content.tensors.at(p->name);
    CHECK(std::memcmp(want.data(), p->value.data(), sizeof(float) * static_cast<size_t>(want.numel())) == 0);
  }
  ro.train_size = 60;
  ro.test_size = 30;
  ro.steps = 10;
  ro.eval_every = 5;
  ro.batch = 8;
  const RegressResult rr = run_regression(ro);
  CHECK(rr.fine_tuned);
  CHECK(rr.policies == 2);  // an encoder run has no policy
  CHECK(rr.weight_decay == doctest::Approx(3e-5));
  CHECK(std::isfinite(rr.final_test_mse));
  // an encoder run of another frame size is refused before any frame is collected
  ro.env_id = "desk_tv_green_hue_noisy";
  ro.label_dims = 9;
  CHECK(status_of([&] { run_regression(ro); }) == DN_EINVAL);
}
