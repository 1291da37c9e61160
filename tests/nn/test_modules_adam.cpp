// Modules (names, parameter counts of algorithm.md §1.10, initialisation, gradients), Adam, SGD, clipping.
#include <cmath>

#include "gradcheck.h"
#include "nn/adam.h"
#include "nn/modules.h"
#include "nn/sgd.h"

using namespace dn;
using namespace dn::nn;
using dn::nn::test::check_gradients;
using dn::nn::test::random_param;

namespace {

struct Encoder : Module {
  explicit Encoder(Rng& rng)
      : conv0(3, 32, 4, 2, rng), conv1(32, 64, 4, 2, rng), conv2(64, 128, 4, 2, rng), conv3(128, 256, 4, 2, rng),
        fc(1024, 1024, rng) {
    register_module("conv0", conv0);
    register_module("conv1", conv1);
    register_module("conv2", conv2);
    register_module("conv3", conv3);
    register_module("fc", fc);
  }
  Conv2d conv0, conv1, conv2, conv3;
  Linear fc;
};

struct Decoder : Module {
  explicit Decoder(Rng& rng)
      : fc(280, 1024, rng), d0(1024, 128, 5, 2, rng), d1(128, 64, 5, 2, rng), d2(64, 32, 6, 2, rng), d3(32, 3, 6, 2, rng) {
    register_module("fc", fc);
    register_module("d0", d0);
    register_module("d1", d1);
    register_module("d2", d2);
    register_module("d3", d3);
  }
  Linear fc;
  ConvTranspose2d d0, d1, d2, d3;
};

struct Model : Module {
  explicit Model(Rng& rng) : encoder(rng) { register_module("encoder", encoder); }
  Encoder encoder;
};

}  // namespace

TEST_CASE("parameter counts of algorithm.md §1.10 and hierarchical names") {
  Rng rng(1);
  const Model model(rng);
  CHECK(model.parameter_count() == 1'739'744);
  const auto params = model.parameters();
  REQUIRE(params.size() == 10);
  CHECK(params[0]->name == "encoder.conv0.weight");
  CHECK(params[0]->value.shape() == Shape{32, 3, 4, 4});
  CHECK(params[9]->name == "encoder.fc.bias");
  CHECK(Decoder(rng).parameter_count() == 3'846'755);
  const MLP reward(140, {400, 400}, 1, rng);
  CHECK(2 * reward.parameter_count() == 434'402);
  CHECK(reward.parameters()[4]->name == "4.weight");
  CHECK(MLP(140, {400, 400, 400, 400}, 12, rng).parameter_count() == 542'412);
  CHECK(MLP(140, {400, 400, 400}, 1, rng).parameter_count() == 377'601);
}

TEST_CASE("PyTorch default initialisation bounds, seeded") {
  Rng a(5), b(5);
  const Linear la(100, 50, a), lb(100, 50, b);
  CHECK(la.weight.value.span()[17] == lb.weight.value.span()[17]);
  float wmax = 0.0f;
  for (float v : la.weight.value.span()) wmax = std::max(wmax, std::abs(v));
  CHECK(wmax <= 0.1f);
  CHECK(wmax > 0.09f);
  // Transposed conv: fan_in = out_channels * k * k = 8 * 9, so the bound is 1 / sqrt(72).
  const ConvTranspose2d d(4, 8, 3, 2, a);
  float dmax = 0.0f;
  for (float v : d.weight.value.span()) dmax = std::max(dmax, std::abs(v));
  CHECK(dmax <= 1.0f / std::sqrt(72.0f));
  CHECK(dmax > 0.8f / std::sqrt(72.0f));
  const GRUCell g(10, 25, a);
  for (const Parameter* p : g.parameters())
    for (float v : p->value.span()) CHECK(std::abs(v) <= 0.2f);
}

TEST_CASE("module gradients: Linear, MLP, Conv2d, ConvTranspose2d, ChannelNorm") {
  Rng rng(2);
  auto x = random_param(Shape{3, 4}, rng, -1, 1, "x");
  const MLP mlp(4, {5, 6}, 2, rng);
  std::vector<Parameter*> ps = mlp.parameters();
  ps.push_back(x.get());
  check_gradients(ps, [&](Tape& t) { return mlp(t.param(*x)); }, {.eps = 1e-3, .rtol = 1e-2, .atol = 3e-3});
  const MLP tanh_mlp(4, {3}, 2, rng, MlpActivation::tanh);
  check_gradients(tanh_mlp.parameters(), [&](Tape& t) { return tanh_mlp(t.param(*x)); });

  auto img = random_param(Shape{2, 2, 6, 6}, rng, -1, 1, "img");
  const Conv2d conv(2, 3, 2, 2, rng);
  const ConvTranspose2d deconv(3, 2, 2, 2, rng);
  std::vector<Parameter*> cp = conv.parameters();
  for (Parameter* p : deconv.parameters()) cp.push_back(p);
  cp.push_back(img.get());
  check_gradients(cp, [&](Tape& t) { return deconv(tanh(conv(t.param(*img)))); });

  // ChannelNorm starts as the plain normalisation (gain 1, bias 0) and trains both.
  ChannelNorm norm(3);
  CHECK(norm.parameter_count() == 6);
  for (int64_t c = 0; c < 3; ++c) CHECK((norm.weight.value[c] == 1.0f && norm.bias.value[c] == 0.0f));
  uniform_fill(norm.weight.value, 1.0f, rng);
  uniform_fill(norm.bias.value, 1.0f, rng);
  std::vector<Parameter*> np = norm.parameters();
  for (Parameter* p : conv.parameters()) np.push_back(p);
  np.push_back(img.get());
  // Over 3 channels the variance can be small at a position: a finer step for the curvature there.
  check_gradients(np, [&](Tape& t) { return tanh(norm(conv(t.param(*img)))); }, {.eps = 1e-3, .rtol = 1e-2, .atol = 3e-3});
}

TEST_CASE("Adam matches hand-computed steps") {
  Parameter w{"w", Tensor(Shape{1}, {1.0f}), Tensor(Shape{1})};
  Adam adam({&w}, AdamOptions{.lr = 0.1, .beta1 = 0.9, .beta2 = 0.999, .eps = 1e-7});
  w.grad[0] = 0.5f;
  adam.step();
  // m = 0.05, v = 2.5e-4; m^ = 0.5, v^ = 0.25; w = 1 - 0.1 * 0.5 / (0.5 + 1e-7)
  CHECK(w.value[0] == doctest::Approx(1.0 - 0.1 * 0.5 / (0.5 + 1e-7)).epsilon(1e-6));
  w.grad[0] = -0.25f;
  adam.step();
  // m = 0.02, v = 3.1225e-4; m^ = 0.02 / 0.19, v^ = 3.1225e-4 / 0.001999
  const double expected = 0.9000000200 - 0.1 * (0.02 / 0.19) / (std::sqrt(3.1225e-4 / 0.001999) + 1e-7);
  CHECK(w.value[0] == doctest::Approx(expected).epsilon(1e-6));
  CHECK(w.value[0] == doctest::Approx(0.873366).epsilon(1e-5));
  CHECK(adam.steps() == 2);
  adam.zero_grad();
  CHECK(w.grad[0] == 0.0f);

  // State round trip: a restored optimiser takes the same next step.
  std::vector<std::pair<std::string, const Tensor*>> tensors;
  std::map<std::string, std::string> meta;
  adam.export_state("model.", tensors, meta);
  CHECK(tensors[0].first == "model.exp_avg.w");
  CHECK(meta.at("model.step") == "2");
  std::map<std::string, Tensor> copies;
  for (const auto& [name, t] : tensors) copies.emplace(name, *t);
  Parameter w2{"w", w.value, Tensor(Shape{1})};
  Adam restored({&w2}, AdamOptions{.lr = 0.1});
  restored.import_state("model.", copies, meta);
  w.grad[0] = w2.grad[0] = 0.3f;
  adam.step();
  restored.step();
  CHECK(w.value[0] == w2.value[0]);
  copies.erase("model.exp_avg_sq.w");
  CHECK_THROWS_AS(restored.import_state("model.", copies, meta), dn::Error);
}

TEST_CASE("Adam weight decay is torch.optim.Adam's L2 term (grad += wd * param); wd = 0 changes nothing") {
  // One step from w = 2, g = 0.5 with wd = 0.1: g' = 0.5 + 0.1 * 2 = 0.7; m = 0.07, v = 4.9e-4;
  // m^ = 0.7, sqrt(v^) = 0.7; w = 2 - 0.01 * 0.7 / (0.7 + 1e-8) = 1.99000000001...
  Parameter w{"w", Tensor(Shape{2}, {2.0f, -4.0f}), Tensor(Shape{2})};
  Adam adam({&w}, AdamOptions{.lr = 0.01, .eps = 1e-8, .weight_decay = 0.1});
  w.grad[0] = 0.5f;
  w.grad[1] = 0.3f;  // g' = 0.3 - 0.4 = -0.1: the decay reverses the step's sign
  adam.step();
  CHECK(w.value[0] == doctest::Approx(2.0 - 0.01 * 0.7 / (0.7 + 1e-8)).epsilon(1e-7));
  CHECK(w.value[1] == doctest::Approx(-4.0 + 0.01 * 0.1 / (0.1 + 1e-8)).epsilon(1e-7));
  // second step, g = 0 (only the decay pulls): g' = 0.1 * w1
  const double w1 = w.value[0];
  w.grad[0] = 0.0f;
  w.grad[1] = 0.0f;
  adam.step();
  const double g2 = 0.1 * w1, m2 = 0.9 * 0.07 + 0.1 * g2, v2 = 0.999 * 4.9e-4 + 0.001 * g2 * g2;
  const double expected = w1 - 0.01 * (m2 / (1 - 0.81)) / (std::sqrt(v2 / (1 - 0.999 * 0.999)) + 1e-8);
  CHECK(w.value[0] == doctest::Approx(expected).epsilon(1e-6));

  // wd = 0 gives bitwise the update of the options without the field
  Parameter a{"a", Tensor(Shape{3}, {1.0f, -2.0f, 0.5f}), Tensor(Shape{3})};
  Parameter b{"b", a.value, Tensor(Shape{3})};
  Adam plain({&a}, AdamOptions{.lr = 0.05});
  Adam zero({&b}, AdamOptions{.lr = 0.05, .weight_decay = 0.0});
  for (int s = 0; s < 3; ++s) {
    for (int i = 0; i < 3; ++i) a.grad[i] = b.grad[i] = 0.1f * static_cast<float>(i + 1) - 0.15f * static_cast<float>(s);
    plain.step();
    zero.step();
  }
  for (int i = 0; i < 3; ++i) CHECK(a.value[i] == b.value[i]);
  // with decay the same gradient moves another way: g' = 0.2 + 0.5 * (-2) = -0.8, so w rises by lr
  Parameter c{"c", Tensor(Shape{3}, {1.0f, -2.0f, 0.5f}), Tensor(Shape{3}, {0.1f, 0.2f, 0.3f})};
  Adam decayed({&c}, AdamOptions{.lr = 0.05, .weight_decay = 0.5});
  decayed.step();
  CHECK(c.value[1] == doctest::Approx(-2.0 + 0.05).epsilon(1e-6));
}

TEST_CASE("SGD with momentum and weight decay matches torch.optim.SGD by hand") {
  // w = 1, lr 0.1, momentum 0.9, wd 0.01.
  // step 1: g' = 0.5 + 0.01 * 1 = 0.51; buf = 0.51 (the first step takes g' itself); w = 1 - 0.051 = 0.949
  // step 2: g' = -0.2 + 0.01 * 0.949 = -0.19051; buf = 0.9 * 0.51 - 0.19051 = 0.26849; w = 0.949 - 0.026849
  Parameter w{"w", Tensor(Shape{1}, {1.0f}), Tensor(Shape{1})};
  Sgd sgd({&w}, SgdOptions{.lr = 0.1, .momentum = 0.9, .weight_decay = 0.01});
  w.grad[0] = 0.5f;
  sgd.step();
  CHECK(w.value[0] == doctest::Approx(0.949).epsilon(1e-6));
  w.grad[0] = -0.2f;
  sgd.step();
  CHECK(w.value[0] == doctest::Approx(0.949 - 0.026849).epsilon(1e-6));
  CHECK(sgd.steps() == 2);
  sgd.zero_grad();
  CHECK(w.grad[0] == 0.0f);
  // no momentum: plain steps; a new lr takes effect at once
  Parameter v{"v", Tensor(Shape{2}, {1.0f, -1.0f}), Tensor(Shape{2}, {0.5f, 0.25f})};
  Sgd plain({&v}, SgdOptions{.lr = 0.2});
  plain.step();
  CHECK(v.value[0] == doctest::Approx(0.9).epsilon(1e-7));
  CHECK(v.value[1] == doctest::Approx(-1.05).epsilon(1e-7));
  plain.set_lr(0.02);
  plain.step();
  CHECK(v.value[0] == doctest::Approx(0.89).epsilon(1e-7));
}

TEST_CASE("global-norm gradient clipping") {
  Parameter a{"a", Tensor(Shape{2}), Tensor(Shape{2}, {3.0f, 0.0f})};
  Parameter b{"b", Tensor(Shape{1}), Tensor(Shape{1}, {4.0f})};
  std::vector<Parameter*> ps{&a, &b};
  CHECK(clip_grad_norm(ps, 10.0) == doctest::Approx(5.0));
  CHECK(a.grad[0] == 3.0f);  // under the limit: unchanged
  CHECK(clip_grad_norm(ps, 1.0) == doctest::Approx(5.0));
  CHECK(a.grad[0] == doctest::Approx(0.6).epsilon(1e-5));
  CHECK(b.grad[0] == doctest::Approx(0.8).epsilon(1e-5));
}
