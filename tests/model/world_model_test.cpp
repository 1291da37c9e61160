#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "core/rng.h"
#include "model/world_model.h"
#include "nn/adam.h"

using namespace dn::model;

namespace {
int64_t count_prefix(const WorldModel& m, const std::string& prefix) {
  int64_t n = 0;
  for (const auto* p : m.parameters())
    if (p->name.rfind(prefix, 0) == 0) n += p->value.numel();
  return n;
}

WorldModelConfig small_config() {
  WorldModelConfig c;
  c.sizes = {16, 4, 16, 4, 0, 0, true};
  c.action_dim = 2;
  c.embedding_size = 32;
  c.cnn_depth = 4;
  c.decoder_hidden = 32;
  c.reward_hidden = 32;
  return c;
}
}  // namespace

TEST_CASE("world model: parameter counts equal the official model (algorithm.md §1.10)") {
  dn::Rng init(0);
  WorldModelConfig c;  // paper defaults, A = 6, 64x64
  WorldModel m(c, init);
  CHECK(count_prefix(m, "transition.") == 541600);
  CHECK(count_prefix(m, "reward_") == 434402);
  CHECK(count_prefix(m, "encoder.") == 1739744);
  CHECK(count_prefix(m, "decoder.") == 3846755);
  CHECK(m.parameter_count() == 6562501);
  CHECK(m.parameters().front()->name == "encoder.conv0.weight");
}

TEST_CASE("world model: RoboDesk 96x96 counts") {
  dn::Rng init(0);
  WorldModelConfig c;
  c.action_dim = 5;
  c.image_size = 96;
  WorldModel m(c, init);
  CHECK(count_prefix(m, "transition.") == 541480);
  CHECK(count_prefix(m, "encoder.") == 2329824);
  CHECK(count_prefix(m, "decoder.") == 2159331);
  CHECK(m.parameter_count() == 5465037);
}

TEST_CASE("world model: the loss falls on a small fixed dataset") {
  dn::Rng init(1), data_rng(2), noise(3);
  WorldModelConfig c = small_config();
  WorldModel m(c, init);
  SequenceBatch batch;
  batch.time = 6;
  batch.batch = 3;
  batch.images.resize(6 * 3 * 3 * 64 * 64);
  batch.actions.resize(6 * 3 * 2);
  batch.rewards.resize(6 * 3);
  // Smooth synthetic images: a blob whose position follows the actions.
  for (int t = 0; t < 6; ++t)
    for (int b = 0; b < 3; ++b) {
      const float ax = static_cast<float>(data_rng.uniform(-1, 1));
      batch.actions[(t * 3 + b) * 2] = ax;
      batch.actions[(t * 3 + b) * 2 + 1] = 0;
      batch.rewards[t * 3 + b] = ax > 0 ? 1.0f : 0.0f;
      float* img = &batch.images[static_cast<size_t>(t * 3 + b) * 3 * 64 * 64];
      for (int ch = 0; ch < 3; ++ch)
        for (int y = 0; y < 64; ++y)
          for (int x = 0; x < 64; ++x) {
            const float dx = (x - 32 - 20 * ax) / 8.0f, dy = (y - 32) / 8.0f;
            img[(ch * 64 + y) * 64 + x] = 0.4f * std::exp(-(dx * dx + dy * dy)) - 0.2f;
          }
    }
  dn::nn::Adam adam(m.parameters(), {.lr = 1e-3});
  dn::nn::Tape tape;
  double first = 0, last = 0, first_reward = 0, last_reward = 0;
  for (int it = 0; it < 60; ++it) {
    tape.clear();
    adam.zero_grad();
    ObserveResult r = m.observe(tape, batch, noise);
    tape.backward(r.loss);
    dn::nn::clip_grad_norm(m.parameters(), 100.0);
    adam.step();
    if (it == 0) first = r.terms.obs_nll, first_reward = r.terms.reward_mse;
    last = r.terms.obs_nll;
    last_reward = r.terms.reward_mse;
    CHECK(std::isfinite(r.terms.total));
    CHECK(r.terms.kl_x >= 0);
    CHECK(r.terms.kl_y >= 0);
  }
  MESSAGE("observation NLL: " << first << " -> " << last << "; reward MSE " << first_reward << " -> " << last_reward);
  CHECK(last < first - 5.0);
  // The reward (blob on the right) is visible in o_t, so the heads on the posterior at t must learn it.
  CHECK(last_reward < 0.5 * first_reward);
}

TEST_CASE("world model: free nats clamp KL_x per element, dreamer has no y") {
  dn::Rng init(4), noise(5);
  WorldModelConfig c = small_config();
  c.sizes.y_belief = c.sizes.y_state = 0;
  WorldModel dreamer(c, init);
  CHECK(dreamer.parameter_count() > 0);
  SequenceBatch batch{2, 2, std::vector<float>(2 * 2 * 3 * 64 * 64, 0.0f), std::vector<float>(8, 0.0f), std::vector<float>(4, 0.0f)};
  dn::nn::Tape tape;
  const ObserveResult r = dreamer.observe(tape, batch, noise);
  CHECK(r.terms.kl_y == 0.0);
  // total = obs + reward + max(KL, 3) per element: at least 3 above the likelihoods.
  CHECK(r.terms.total >= r.terms.obs_nll + r.terms.reward_nll + 3.0 - 1e-3);
}

TEST_CASE("world model: model.reward_scale weights the reward likelihood in the loss and its gradient") {
  // Same weights, batch and noise: the loss grows by (s - 1) * reward_nll, and the reward head's
  // gradient (which only the reward term reaches) scales by s.
  SequenceBatch batch{2, 2, std::vector<float>(2 * 2 * 3 * 64 * 64, 0.1f), std::vector<float>(8, 0.5f),
                      {0.0f, 1.0f, 2.0f, 0.5f}};
  auto run = [&](float scale, std::vector<float>& reward_grad) {
    WorldModelConfig c = small_config();
    c.reward_scale = scale;
    dn::Rng init(4), noise(5);
    WorldModel m(c, init);
    dn::nn::Tape tape;
    const ObserveResult r = m.observe(tape, batch, noise);
    tape.backward(r.loss);
    for (const auto* p : m.parameters())
      if (p->name.rfind("reward_x.", 0) == 0)
        for (int64_t i = 0; i < p->grad.numel(); ++i) reward_grad.push_back(p->grad.data()[i]);
    return r.terms;
  };
  std::vector<float> g1, g10;
  const LossTerms one = run(1.0f, g1), ten = run(10.0f, g10);
  CHECK(ten.reward_nll == doctest::Approx(one.reward_nll).epsilon(1e-6));
  CHECK(ten.total == doctest::Approx(one.total + 9.0 * one.reward_nll).epsilon(1e-6));
  REQUIRE(g1.size() == g10.size());
  REQUIRE(!g1.empty());
  double largest = 0, worst = 0;  // float sums: compare against the largest element
  for (size_t i = 0; i < g1.size(); ++i) largest = std::max(largest, std::abs(10.0 * g1[i]));
  for (size_t i = 0; i < g1.size(); ++i) worst = std::max(worst, std::abs(g10[i] - 10.0 * g1[i]));
  CHECK(largest > 0);
  CHECK(worst <= 1e-4 * largest);
}

TEST_CASE("world model: reward_x_mse measures r_x alone, the reward the policy is trained on") {
  SequenceBatch batch{2, 2, std::vector<float>(2 * 2 * 3 * 64 * 64, 0.1f), std::vector<float>(8, 0.5f),
                      {0.0f, 1.0f, 2.0f, 0.5f}};
  auto terms_with_zeroed = [&](const std::string& head) {
    dn::Rng init(4), noise(5);
    WorldModel m(small_config(), init);
    for (auto* p : m.parameters())
      if (p->name.rfind(head, 0) == 0) std::fill(p->value.data(), p->value.data() + p->value.numel(), 0.0f);
    dn::nn::Tape tape;
    return m.observe(tape, batch, noise).terms;
  };
  const LossTerms both = terms_with_zeroed("none");
  CHECK(both.reward_x_mse != doctest::Approx(both.reward_mse));  // r_y contributes
  // r_x = 0: its error is the mean squared reward, (0 + 1 + 4 + 0.25) / 4.
  CHECK(terms_with_zeroed("reward_x.").reward_x_mse == doctest::Approx(1.3125).epsilon(1e-6));
  // r_y = 0: the whole prediction is r_x.
  const LossTerms x_only = terms_with_zeroed("reward_y.");
  CHECK(x_only.reward_x_mse == doctest::Approx(x_only.reward_mse).epsilon(1e-5));
}

TEST_CASE("world model: KL balancing keeps the loss and splits the KL gradient between prior and posterior") {
  // The prior heads (x_prior_out, y_prior_out) get gradient only from the KL terms, through the prior
  // side: with balance b it is b times the plain KL's. The loss values are the same.
  dn::Rng data(9);
  SequenceBatch batch{3, 2, std::vector<float>(3 * 2 * 3 * 64 * 64), std::vector<float>(12), std::vector<float>(6, 0.0f)};
  for (auto& v : batch.images) v = static_cast<float>(data.uniform(-0.5, 0.5));
  for (auto& v : batch.actions) v = static_cast<float>(data.uniform(-1, 1));
  auto run = [&](double balance, const std::string& prefix, std::vector<float>& grad) {
    WorldModelConfig c = small_config();
    c.kl.free_nats_x = 0;  // no clamp: every element carries gradient
    c.kl.balance = balance;
    dn::Rng init(4), noise(5);
    WorldModel m(c, init);
    dn::nn::Tape tape;
    const ObserveResult r = m.observe(tape, batch, noise);
    tape.backward(r.loss);
    for (const auto* p : m.parameters())
      if (p->name.rfind(prefix, 0) == 0) grad.insert(grad.end(), p->grad.data(), p->grad.data() + p->grad.numel());
    return r.terms;
  };
  for (const char* prior : {"transition.x_prior_out.", "transition.y_prior_out."}) {
    CAPTURE(prior);
    std::vector<float> plain, balanced;
    const LossTerms a = run(0.0, prior, plain), b = run(0.8, prior, balanced);
    CHECK(b.total == doctest::Approx(a.total).epsilon(1e-6));
    CHECK(b.kl_x == doctest::Approx(a.kl_x).epsilon(1e-6));
    REQUIRE(plain.size() == balanced.size());
    double largest = 0, worst = 0;
    for (size_t i = 0; i < plain.size(); ++i) {
      largest = std::max(largest, std::abs(0.8 * plain[i]));
      worst = std::max(worst, std::abs(balanced[i] - 0.8 * plain[i]));
    }
    CHECK(largest > 0);
    CHECK(worst <= 1e-4 * largest);
  }
}

TEST_CASE("world model: model.cnn_activation = elu keeps the parameters and changes the conv nets' outputs") {
  WorldModelConfig relu_config = small_config(), elu_config = small_config();
  elu_config.conv_style.activation = ConvActivation::elu;
  dn::Rng init_a(4), init_b(4);
  WorldModel relu_model(relu_config, init_a), elu_model(elu_config, init_b);
  REQUIRE(relu_model.parameter_count() == elu_model.parameter_count());
  for (size_t i = 0; i < relu_model.parameters().size(); ++i) {  // the same initial weights
    const auto& a = relu_model.parameters()[i]->value;
    const auto& b = elu_model.parameters()[i]->value;
    CHECK(std::equal(a.data(), a.data() + a.numel(), b.data()));
  }
  dn::Rng data(2);
  std::vector<float> images(2 * 3 * 64 * 64);
  for (auto& v : images) v = static_cast<float>(data.uniform(-0.5, 0.5));
  std::vector<float> features(2 * small_config().sizes.full_feature());
  for (auto& v : features) v = static_cast<float>(data.uniform(-2, 2));
  dn::nn::Tape tape;
  const auto e_relu = relu_model.encoder()(tape.constant(dn::nn::Shape{2, 3, 64, 64}, images));
  const auto e_elu = elu_model.encoder()(tape.constant(dn::nn::Shape{2, 3, 64, 64}, images));
  const auto f = tape.constant(dn::nn::Shape{2, small_config().sizes.full_feature()}, features);
  const auto d_relu = relu_model.decoder()(f), d_elu = elu_model.decoder()(f);
  double de = 0, dd = 0;
  for (int64_t i = 0; i < e_relu.numel(); ++i) de += std::abs(e_relu.data()[i] - e_elu.data()[i]);
  for (int64_t i = 0; i < d_relu.numel(); ++i) dd += std::abs(d_relu.data()[i] - d_elu.data()[i]);
  CHECK(de > 1e-3);
  CHECK(dd > 1e-3);
}

TEST_CASE("world model: model.cnn_norm = channel adds a gain and bias per hidden conv channel and normalises them") {
  WorldModelConfig plain_config = small_config(), norm_config = small_config();
  norm_config.conv_style.channel_norm = true;
  dn::Rng init_a(4), init_b(4);
  WorldModel plain(plain_config, init_a), normed(norm_config, init_b);
  // Encoder channels 4, 8, 16, 32; decoder: its Linear's 32, then 16, 8, 4 (the last deconv has none).
  CHECK(normed.parameter_count() - plain.parameter_count() == 2 * (4 + 8 + 16 + 32) + 2 * (32 + 16 + 8 + 4));
  int norms = 0;
  for (const auto* p : normed.parameters()) norms += p->name.find(".norm") != std::string::npos;
  CHECK(norms == 2 * (4 + 4));
  // The other parameters start from the same values: the norms draw nothing from the init stream.
  for (const auto* p : plain.parameters()) {
    const auto* q = normed.parameters()[0];
    for (const auto* r : normed.parameters())
      if (r->name == p->name) q = r;
    REQUIRE(q->name == p->name);
    CHECK(std::equal(p->value.data(), p->value.data() + p->value.numel(), q->value.data()));
  }
  dn::Rng data(2);
  std::vector<float> images(2 * 3 * 64 * 64);
  for (auto& v : images) v = static_cast<float>(data.uniform(-0.5, 0.5));
  dn::nn::Tape tape;
  const auto x = tape.constant(dn::nn::Shape{2, 3, 64, 64}, images);
  const auto a = plain.encoder()(x), b = normed.encoder()(x);
  double diff = 0;
  for (int64_t i = 0; i < a.numel(); ++i) diff += std::abs(a.data()[i] - b.data()[i]);
  CHECK(diff > 1e-3);
}
