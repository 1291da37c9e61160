// SAC core (lib/agent/sac.h): every loss recomputed in double precision from the parameters and the
// same noise, the gradients against finite differences, the Adam and Polyak steps, the temperature's
// direction, the intervals, determinism and a small bandit it has to solve.
#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "agent/sac.h"
#include "core/rng.h"
#include "nn/tape.h"
#include "nn/threads.h"

using dn::Rng;
using dn::agent::Sac;
using dn::agent::SacConfig;
using dn::agent::SacTerms;
using dn::agent::Transitions;
namespace nn = dn::nn;

namespace {

// ---- double-precision reference forward passes ----

struct Layer {
  int64_t in = 0, out = 0;
  std::vector<double> w, b;  // [out, in], [out]
};

struct Net {
  std::vector<Layer> layers;
  nn::MlpActivation act = nn::MlpActivation::elu;

  std::vector<double> operator()(const std::vector<double>& x) const {
    std::vector<double> h = x;
    for (size_t l = 0; l < layers.size(); ++l) {
      const Layer& L = layers[l];
      std::vector<double> y(static_cast<size_t>(L.out));
      for (int64_t o = 0; o < L.out; ++o) {
        double s = L.b[o];
        for (int64_t i = 0; i < L.in; ++i) s += L.w[o * L.in + i] * h[i];
        if (l + 1 < layers.size()) {
          if (act == nn::MlpActivation::elu) s = s > 0 ? s : std::expm1(s);
          else if (act == nn::MlpActivation::relu) s = std::max(s, 0.0);
          else s = std::tanh(s);
        }
        y[o] = s;
      }
      h = std::move(y);
    }
    return h;
  }
  // Every weight and bias in parameter order, for finite differences.
  std::vector<double*> values() {
    std::vector<double*> v;
    for (Layer& L : layers) {
      for (double& x : L.w) v.push_back(&x);
      for (double& x : L.b) v.push_back(&x);
    }
    return v;
  }
};

// An MLP's parameters (weight, bias, weight, bias, ... as nn::MLP registers them) in double.
Net net_of(const std::vector<nn::Parameter*>& params, nn::MlpActivation act) {
  Net net;
  net.act = act;
  for (size_t k = 0; k + 1 < params.size(); k += 2) {
    Layer L;
    L.out = params[k]->value.shape()[0];
    L.in = params[k]->value.shape()[1];
    L.w.assign(params[k]->value.data(), params[k]->value.data() + params[k]->value.numel());
    L.b.assign(params[k + 1]->value.data(), params[k + 1]->value.data() + params[k + 1]->value.numel());
    net.layers.push_back(std::move(L));
  }
  return net;
}

struct Snapshot {
  Net actor, q1, q2, q1_target, q2_target;
  double log_alpha = 0;
};

std::vector<nn::Parameter*> group(const Sac& sac, const std::string& name) {
  for (auto& [n, params] : sac.parameter_groups())
    if (n == name) return params;
  FAIL("no parameter group " << name);
  return {};
}

Snapshot snapshot(const Sac& sac) {
  const auto act = sac.config().activation;
  return {net_of(group(sac, "actor"), act), net_of(group(sac, "q1"), act), net_of(group(sac, "q2"), act),
          net_of(group(sac, "q1_target"), act), net_of(group(sac, "q2_target"), act), sac.log_alpha().value[0]};
}

double softplus(double x) { return x > 0 ? x + std::log1p(std::exp(-x)) : std::log1p(std::exp(x)); }

// The actor's pre-tanh Gaussian for one row of features.
void distribution(const SacConfig& c, const Net& actor, const std::vector<double>& x, int64_t A, std::vector<double>& mean,
                  std::vector<double>& std) {
  const std::vector<double> out = actor(x);
  mean.resize(static_cast<size_t>(A));
  std.resize(static_cast<size_t>(A));
  for (int64_t i = 0; i < A; ++i) {
    const double m = out[i], raw = out[A + i];
    if (c.actor_kind == SacConfig::ActorKind::tanh_normal_scaled) {
      mean[i] = c.mean_scale * std::tanh(m / c.mean_scale);
      std[i] = softplus(raw + std::log(std::expm1(c.init_std))) + c.min_std;
    } else {
      mean[i] = m;
      std[i] = std::exp(c.log_std_min + 0.5 * (c.log_std_max - c.log_std_min) * (std::tanh(raw) + 1));
    }
  }
}

// log N(u; mean, std) - log|d tanh(u)/du|, summed: the tanh-Normal's log-prob of tanh(u).
double tanh_normal_log_prob(const std::vector<double>& u, const std::vector<double>& mean, const std::vector<double>& std) {
  double lp = 0;
  for (size_t i = 0; i < u.size(); ++i) {
    const double z = (u[i] - mean[i]) / std[i];
    lp += -0.5 * z * z - std::log(std[i]) - 0.5 * std::log(2 * std::numbers::pi);
    lp -= 2 * (std::numbers::ln2 - u[i] - softplus(-2 * u[i]));
  }
  return lp;
}

double q_of(const Net& q, const std::vector<double>& x, const std::vector<double>& a) {
  std::vector<double> in = x;
  in.insert(in.end(), a.begin(), a.end());
  return q(in)[0];
}

// ---- batches ----

struct Batch {
  int64_t count = 0, feature = 0, action_dim = 0;
  std::vector<float> obs, action, reward, next_obs, nonterminal;

  Transitions view(bool with_nonterminal = true) const {
    return {count,           obs.data(), action.data(), reward.data(),
            next_obs.data(), with_nonterminal ? nonterminal.data() : nullptr};
  }
  std::vector<double> row(const std::vector<float>& v, int64_t r, int64_t width) const {
    return std::vector<double>(v.begin() + r * width, v.begin() + (r + 1) * width);
  }
};

Batch random_batch(int64_t count, int64_t feature, int64_t action_dim, Rng& rng) {
  Batch b{count, feature, action_dim, {}, {}, {}, {}, {}};
  for (int64_t i = 0; i < count * feature; ++i) b.obs.push_back(static_cast<float>(rng.uniform(-1, 1)));
  for (int64_t i = 0; i < count * feature; ++i) b.next_obs.push_back(static_cast<float>(rng.uniform(-1, 1)));
  for (int64_t i = 0; i < count * action_dim; ++i) b.action.push_back(static_cast<float>(rng.uniform(-1, 1)));
  for (int64_t i = 0; i < count; ++i) b.reward.push_back(static_cast<float>(rng.uniform(-1, 1)));
  for (int64_t i = 0; i < count; ++i) b.nonterminal.push_back(i % 3 == 2 ? 0.0f : 1.0f);  // some terminal rows
  return b;
}

// The noise update() draws: count x A normals for a~, then count x A for a' (rounded to float as the tape does).
struct Noise {
  std::vector<double> current, next;
};
Noise noise_of(Rng rng, int64_t count, int64_t action_dim) {
  Noise n;
  for (int64_t i = 0; i < count * action_dim; ++i) n.current.push_back(static_cast<float>(rng.normal()));
  for (int64_t i = 0; i < count * action_dim; ++i) n.next.push_back(static_cast<float>(rng.normal()));
  return n;
}

// ---- the reference losses ----

struct OnPolicy {
  std::vector<std::vector<double>> u, action;  // per row
  std::vector<double> log_prob;
};

OnPolicy sample(const SacConfig& c, const Net& actor, const Batch& b, const std::vector<double>& eps, bool next_state) {
  OnPolicy s;
  std::vector<double> mean, std;
  for (int64_t r = 0; r < b.count; ++r) {
    distribution(c, actor, b.row(next_state ? b.next_obs : b.obs, r, b.feature), b.action_dim, mean, std);
    std::vector<double> u(static_cast<size_t>(b.action_dim)), a(u.size());
    for (int64_t i = 0; i < b.action_dim; ++i) {
      u[i] = mean[i] + std[i] * eps[r * b.action_dim + i];
      a[i] = std::tanh(u[i]);
    }
    s.log_prob.push_back(tanh_normal_log_prob(u, mean, std));
    s.u.push_back(u);
    s.action.push_back(a);
  }
  return s;
}

std::vector<double> targets(const SacConfig& c, const Snapshot& before, const Batch& b, const Noise& noise,
                            bool with_nonterminal) {
  const double alpha = std::exp(before.log_alpha);
  const OnPolicy current = sample(c, before.actor, b, noise.current, false);
  const OnPolicy next = sample(c, before.actor, b, noise.next, true);
  std::vector<double> y;
  std::vector<double> mean, std;
  for (int64_t r = 0; r < b.count; ++r) {
    const std::vector<double> s_next = b.row(b.next_obs, r, b.feature);
    double log_p = next.log_prob[r];
    if (c.official_target_logprob) {  // the current-state sample under the next-state distribution
      distribution(c, before.actor, s_next, b.action_dim, mean, std);
      log_p = tanh_normal_log_prob(current.u[r], mean, std);
    }
    const double q =
        std::min(q_of(before.q1_target, s_next, next.action[r]), q_of(before.q2_target, s_next, next.action[r]));
    const double nonterminal = with_nonterminal ? b.nonterminal[r] : 1.0;
    y.push_back(b.reward[r] + c.discount * nonterminal * (q - alpha * log_p));
  }
  return y;
}

double q_loss_of(const SacConfig& c, const Net& q1, const Net& q2, const Batch& b, const std::vector<double>& y) {
  double se1 = 0, se2 = 0;
  for (int64_t r = 0; r < b.count; ++r) {
    const auto s = b.row(b.obs, r, b.feature), a = b.row(b.action, r, b.action_dim);
    se1 += std::pow(q_of(q1, s, a) - y[r], 2);
    se2 += std::pow(q_of(q2, s, a) - y[r], 2);
  }
  const double mse1 = se1 / b.count, mse2 = se2 / b.count;
  return c.q_loss_half ? 0.5 * mse1 + 0.5 * mse2 : mse1 + mse2;
}

double actor_loss_of(const SacConfig& c, const Net& actor, const Net& q1, const Net& q2, double alpha, const Batch& b,
                     const Noise& noise) {
  const OnPolicy current = sample(c, actor, b, noise.current, false);
  double sum = 0;
  for (int64_t r = 0; r < b.count; ++r) {
    const auto s = b.row(b.obs, r, b.feature);
    sum += alpha * current.log_prob[r] - std::min(q_of(q1, s, current.action[r]), q_of(q2, s, current.action[r]));
  }
  return sum / b.count;
}

double alpha_loss_of(const SacConfig& c, double log_alpha, double mean_log_prob, double target_entropy) {
  const double gap = mean_log_prob + target_entropy;
  return c.alpha_loss_uses_log_alpha ? -log_alpha * gap : std::exp(log_alpha) * -gap;
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

bool close(double a, double b, double rtol = 1e-5) { return std::abs(a - b) <= rtol * std::max(std::abs(b), 1e-3); }

// ---- configs ----

// feature 3, A 2, hidden 4: small enough to difference every parameter.
SacConfig tiny_config() {
  SacConfig c;
  c.hidden = 4;
  c.q_layers = 2;
  c.actor_hidden = 4;
  c.actor_layers = 1;
  c.init_alpha = 0.7;
  c.tau = 0.5;  // targets visibly apart from the online nets after a warm-up update
  return c;
}

// pytorch_sac's choices (state SAC): clipped log-std actor, ReLU, orthogonal init, summed MSE, alpha form.
SacConfig pytorch_sac_config() {
  SacConfig c = tiny_config();
  c.actor_kind = SacConfig::ActorKind::tanh_normal_clipped_log_std;
  c.activation = nn::MlpActivation::relu;
  c.init = SacConfig::Init::orthogonal;
  c.official_target_logprob = false;
  c.q_loss_half = false;
  c.alpha_loss_uses_log_alpha = false;
  return c;
}

constexpr int64_t kFeature = 3, kActions = 2, kCount = 5;

// Runs one update after `warmup` others and checks every term against the double-precision reference;
// returns the terms of the checked update.
SacTerms check_update_against_reference(const SacConfig& c, int warmup = 2) {
  Rng init(11), data(12), rng(13);
  Sac sac(kFeature, kActions, c, init);
  nn::Tape tape;
  for (int k = 0; k < warmup; ++k) sac.update(tape, random_batch(kCount, kFeature, kActions, data).view(), rng);
  const Batch b = random_batch(kCount, kFeature, kActions, data);
  const Snapshot before = snapshot(sac);
  const Noise noise = noise_of(rng, kCount, kActions);
  const SacTerms terms = sac.update(tape, b.view(), rng);
  const Snapshot after = snapshot(sac);

  const std::vector<double> y = targets(c, before, b, noise, true);
  const double alpha = std::exp(before.log_alpha);
  const double log_prob = mean(sample(c, before.actor, b, noise.current, false).log_prob);
  double q_mean = 0;
  for (int64_t r = 0; r < b.count; ++r) {
    const auto s = b.row(b.obs, r, b.feature), a = b.row(b.action, r, b.action_dim);
    q_mean += 0.5 * (q_of(before.q1, s, a) + q_of(before.q2, s, a)) / b.count;
  }
  CHECK(close(terms.alpha, alpha));
  CHECK(close(terms.log_prob, log_prob));
  CHECK(close(terms.target_mean, mean(y)));
  CHECK(close(terms.q_mean, q_mean));
  CHECK(close(terms.q_loss, q_loss_of(c, before.q1, before.q2, b, y)));
  // The actor loss goes through the Q nets after their step (after.q1/q2), with the actor before its own.
  CHECK(close(terms.actor_loss, actor_loss_of(c, before.actor, after.q1, after.q2, alpha, b, noise)));
  CHECK(close(terms.alpha_loss, alpha_loss_of(c, before.log_alpha, log_prob, sac.target_entropy())));
  return terms;
}

std::vector<float> values_of(const std::vector<nn::Parameter*>& params) {
  std::vector<float> v;
  for (const nn::Parameter* p : params) v.insert(v.end(), p->value.data(), p->value.data() + p->value.numel());
  return v;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("sac: construction, groups and optimisers") {
  Rng init(1);
  SacConfig c = tiny_config();
  Sac sac(kFeature, kActions, c, init);
  const auto groups = sac.parameter_groups();
  REQUIRE(groups.size() == 6);
  const char* names[] = {"actor", "q1", "q2", "q1_target", "q2_target", "log_alpha"};
  for (size_t k = 0; k < 6; ++k) CHECK(groups[k].first == names[k]);
  CHECK(groups[0].second.front()->name == "net.0.weight");
  CHECK(groups[1].second.front()->value.shape() == nn::Shape{4, kFeature + kActions});  // [s, a] input
  CHECK(groups[1].second.size() == 2 * (c.q_layers + 1));
  CHECK(groups[5].second.front()->name == "value");
  CHECK(groups[5].second.front()->value.shape().rank() == 0);
  CHECK(sac.alpha() == doctest::Approx(0.7).epsilon(1e-6));
  CHECK(sac.target_entropy() == -kActions);
  // Targets start as exact copies; the two Q nets differ.
  CHECK(bitwise_equal(values_of(sac.q1().parameters()), values_of(sac.q1_target().parameters())));
  CHECK(bitwise_equal(values_of(sac.q2().parameters()), values_of(sac.q2_target().parameters())));
  CHECK_FALSE(bitwise_equal(values_of(sac.q1().parameters()), values_of(sac.q2().parameters())));
  auto opts = sac.optimizers();
  REQUIRE(opts.size() == 4);
  CHECK(opts[0].first == "actor_opt");
  CHECK(opts[1].first == "q1_opt");
  CHECK(opts[1].second->parameters() == groups[1].second);
  CHECK(opts[2].first == "q2_opt");
  CHECK(opts[2].second->parameters() == groups[2].second);
  CHECK(opts[3].first == "alpha_opt");
  Rng data(2);
  nn::Tape tape;
  CHECK_THROWS(sac.update(tape, Transitions{}, data));
}

TEST_CASE("sac: every term equals a double-precision recomputation (official latent SAC)") {
  const SacTerms official = check_update_against_reference(tiny_config());
  SacConfig textbook_config = tiny_config();
  textbook_config.official_target_logprob = false;
  const SacTerms textbook = check_update_against_reference(textbook_config);
  // Same seeds, same weights and noise up to the checked update's target: only log p differs there.
  MESSAGE("target mean: official " << official.target_mean << ", textbook " << textbook.target_mean);
  CHECK(std::abs(official.target_mean - textbook.target_mean) > 1e-2);
}

TEST_CASE("sac: every term equals a double-precision recomputation (pytorch_sac forms)") {
  check_update_against_reference(pytorch_sac_config());
  SacConfig official_logprob = pytorch_sac_config();
  official_logprob.official_target_logprob = true;
  check_update_against_reference(official_logprob);
}

TEST_CASE("sac: no nonterminal means all 1; zeros cut the bootstrap") {
  Rng init(3), data(4), rng(5);
  const SacConfig c = tiny_config();
  Sac sac(kFeature, kActions, c, init);
  nn::Tape tape;
  const Batch b = random_batch(kCount, kFeature, kActions, data);
  const Snapshot before = snapshot(sac);
  const Noise noise = noise_of(rng, kCount, kActions);
  const SacTerms terms = sac.update(tape, b.view(false), rng);
  CHECK(close(terms.target_mean, mean(targets(c, before, b, noise, false))));
  CHECK_FALSE(close(terms.target_mean, mean(targets(c, before, b, noise, true))));
}

TEST_CASE("sac: the gradients equal finite differences of the losses (Q frozen for the actor's)") {
  for (const SacConfig& c : {tiny_config(), pytorch_sac_config()}) {
    Rng init(21), data(22), rng(23);
    Sac sac(kFeature, kActions, c, init);
    nn::Tape tape;
    sac.update(tape, random_batch(kCount, kFeature, kActions, data).view(), rng);
    const Batch b = random_batch(kCount, kFeature, kActions, data);
    Snapshot before = snapshot(sac);
    const Noise noise = noise_of(rng, kCount, kActions);
    sac.update(tape, b.view(), rng);
    const Snapshot after = snapshot(sac);
    const double alpha = std::exp(before.log_alpha);
    const std::vector<double> y = targets(c, before, b, noise, true);

    // After update(), each Parameter's grad is its step's gradient (no clipping configured).
    const auto compare = [&](const std::vector<nn::Parameter*>& params, Net& net, const auto& loss,
                             const std::string& what) {
      std::vector<double*> weights = net.values();
      std::vector<float> analytic;
      for (const nn::Parameter* p : params)
        analytic.insert(analytic.end(), p->grad.data(), p->grad.data() + p->grad.numel());
      REQUIRE(analytic.size() == weights.size());
      int failures = 0, kinks = 0;
      double largest = 0;
      const double centre = loss();
      for (size_t i = 0; i < weights.size(); ++i) {
        const double w = *weights[i], h = 1e-6;
        *weights[i] = w + h;
        const double up = loss();
        *weights[i] = w - h;
        const double down = loss();
        *weights[i] = w;
        const double numeric = (up - down) / (2 * h);
        // A ReLU unit exactly at 0 (zero bias, zero input: a dead unit under orthogonal init) has one-sided
        // slopes that differ; the central difference is then their average, not a gradient.
        const double forward = (up - centre) / h, backward = (centre - down) / h;
        if (std::abs(forward - backward) > 1e-3 * std::max(std::abs(numeric), 1e-2)) {
          ++kinks;
          continue;
        }
        largest = std::max(largest, std::abs(numeric));
        if (std::abs(analytic[i] - numeric) > 1e-4 * std::max(std::abs(numeric), 1e-2)) {
          if (++failures <= 5)
            FAIL_CHECK(what << " gradient [" << i << "]: analytic " << analytic[i] << ", numeric " << numeric);
        }
      }
      CHECK(failures == 0);
      CHECK(kinks <= 2);
      CHECK(largest > 1e-3);  // the check is not vacuous
    };
    const auto actor_loss = [&] { return actor_loss_of(c, before.actor, after.q1, after.q2, alpha, b, noise); };
    compare(group(sac, "actor"), before.actor, actor_loss, "actor");
    compare(group(sac, "q1"), before.q1, [&] { return q_loss_of(c, before.q1, before.q2, b, y); }, "q1");
    compare(group(sac, "q2"), before.q2, [&] { return q_loss_of(c, before.q1, before.q2, b, y); }, "q2");
    const double log_prob = mean(sample(c, before.actor, b, noise.current, false).log_prob);
    const double h = 1e-6;
    const double numeric = (alpha_loss_of(c, before.log_alpha + h, log_prob, sac.target_entropy()) -
                            alpha_loss_of(c, before.log_alpha - h, log_prob, sac.target_entropy())) / (2 * h);
    CHECK(sac.log_alpha().grad[0] == doctest::Approx(numeric).epsilon(1e-4));
  }
}

TEST_CASE("sac: one update moves each online parameter by one Adam step and each target by Polyak, exactly") {
  SacConfig c = tiny_config();
  c.tau = 0.25;
  Rng init(31), data(32), rng(33);
  Sac sac(kFeature, kActions, c, init);
  const auto groups_before = sac.parameter_groups();
  std::vector<std::vector<float>> before;
  for (const auto& [name, params] : groups_before) before.push_back(values_of(params));
  nn::Tape tape;
  sac.update(tape, random_batch(kCount, kFeature, kActions, data).view(), rng);
  const auto groups = sac.parameter_groups();

  // Adam's first step is lr g / (|g| + eps) (bias-corrected moments g and g^2): sign-sized moves of the
  // gradients that the finite-difference test checks.
  const auto check_adam = [&](size_t g, double lr) {
    size_t i = 0;
    int moved = 0;
    for (const nn::Parameter* p : groups[g].second)
      for (int64_t j = 0; j < p->value.numel(); ++j, ++i) {
        const float old = before[g][i], now = p->value[j], grad = p->grad[j];
        const double expected = -lr * grad / (std::abs(grad) + c.adam_eps);
        const double ulp = std::nextafter(std::abs(old), INFINITY) - std::abs(old);
        CHECK(std::abs((static_cast<double>(now) - old) - expected) <= 2 * ulp + 1e-5 * lr);
        moved += now != old;
      }
    CHECK(moved > 0);
  };
  check_adam(0, c.actor_lr);
  check_adam(1, c.q_lr);
  check_adam(2, c.q_lr);
  check_adam(5, c.alpha_lr);
  // Polyak, bit for bit: target = fma(tau, online_new, (1 - tau) * target_old).
  const float keep = static_cast<float>(1 - c.tau), mix = static_cast<float>(c.tau);
  for (const auto& [online, target] : {std::pair{1, 3}, std::pair{2, 4}}) {
    const std::vector<float> now = values_of(groups[target].second), online_now = values_of(groups[online].second);
    std::vector<float> expected(now.size());
    for (size_t i = 0; i < now.size(); ++i) expected[i] = std::fma(mix, online_now[i], keep * before[target][i]);
    CHECK(bitwise_equal(now, expected));
    CHECK_FALSE(bitwise_equal(now, before[target]));
  }
}

TEST_CASE("sac: the temperature rises while the policy is too certain and falls while too uncertain") {
  // The entropy estimate is -log pi(a~|s). Too certain: -log pi < H, i.e. g = log pi + H > 0.
  //   log-alpha form, L = -mean(log_alpha g):   dL/dlog_alpha = -mean(g) < 0  -> log alpha rises;
  //   alpha form,     L = mean(alpha (-g)):     dL/dlog_alpha = -alpha mean(g) < 0 -> rises as well.
  // Too uncertain (g < 0): both fall. (So alpha falls only when the log-prob is BELOW -H.)
  for (const bool log_form : {true, false}) {
    for (const double margin : {20.0, -20.0}) {
      CAPTURE(log_form);
      CAPTURE(margin);
      SacConfig c = tiny_config();
      c.alpha_loss_uses_log_alpha = log_form;
      Rng probe_init(41), data(42), probe_rng(43);
      const Batch b = random_batch(64, kFeature, kActions, data);
      nn::Tape tape;
      double log_prob = 0;
      {  // the policy's log-prob on this batch, so the target entropy can sit `margin` from it
        Sac probe(kFeature, kActions, c, probe_init);
        log_prob = probe.update(tape, b.view(), probe_rng).log_prob;
      }
      c.target_entropy = -log_prob + margin;  // log pi + H = margin on average
      Rng init(41), rng(43);
      Sac sac(kFeature, kActions, c, init);
      double alpha = sac.alpha();
      for (int k = 0; k < 5; ++k) {
        const SacTerms t = sac.update(tape, b.view(), rng);
        CHECK(t.log_prob + sac.target_entropy() == doctest::Approx(margin).epsilon(0.5));
        if (margin > 0) CHECK(sac.alpha() > alpha);
        else CHECK(sac.alpha() < alpha);
        alpha = sac.alpha();
      }
    }
  }
}

TEST_CASE("sac: actor and target intervals follow steps(), which set_steps restores") {
  SacConfig c = tiny_config();
  c.actor_update_interval = 2;
  c.target_update_interval = 3;
  Rng init(51), data(52), rng(53);
  Sac sac(kFeature, kActions, c, init);
  nn::Tape tape;
  for (int64_t k = 0; k < 6; ++k) {
    CAPTURE(k);
    CHECK(sac.steps() == k);
    const auto actor = values_of(group(sac, "actor")), q1 = values_of(group(sac, "q1"));
    const auto target = values_of(group(sac, "q1_target"));
    const double alpha = sac.alpha();
    const SacTerms t = sac.update(tape, random_batch(kCount, kFeature, kActions, data).view(), rng);
    CHECK_FALSE(bitwise_equal(values_of(group(sac, "q1")), q1));  // the Q step runs every update
    CHECK(bitwise_equal(values_of(group(sac, "actor")), actor) == (k % 2 != 0));
    CHECK((sac.alpha() == alpha) == (k % 2 != 0));
    CHECK((t.actor_loss == 0) == (k % 2 != 0));
    CHECK(bitwise_equal(values_of(group(sac, "q1_target")), target) == (k % 3 != 0));
  }
  sac.set_steps(7);  // as a checkpoint load would: update 7 is odd, so no actor step
  const auto actor = values_of(group(sac, "actor"));
  sac.update(tape, random_batch(kCount, kFeature, kActions, data).view(), rng);
  CHECK(bitwise_equal(values_of(group(sac, "actor")), actor));
  CHECK(sac.steps() == 8);
}

TEST_CASE("sac: gradient clipping bounds the clipped norm and reports the raw one") {
  SacConfig c = tiny_config();
  c.q_grad_clip = 1e-3;
  c.actor_grad_clip = 1e-3;
  Rng init(61), data(62), rng(63);
  Sac sac(kFeature, kActions, c, init);
  nn::Tape tape;
  const SacTerms t = sac.update(tape, random_batch(kCount, kFeature, kActions, data).view(), rng);
  const auto norm = [](const std::vector<nn::Parameter*>& params) {
    double sq = 0;
    for (const nn::Parameter* p : params)
      for (float g : p->grad.span()) sq += static_cast<double>(g) * g;
    return std::sqrt(sq);
  };
  std::vector<nn::Parameter*> q = group(sac, "q1");
  for (nn::Parameter* p : group(sac, "q2")) q.push_back(p);
  CHECK(t.q_grad_norm > 1e-2);
  CHECK(t.actor_grad_norm > 1e-2);
  CHECK(norm(q) == doctest::Approx(1e-3).epsilon(1e-3));
  CHECK(norm(group(sac, "actor")) == doctest::Approx(1e-3).epsilon(1e-3));
}

TEST_CASE("sac: orthogonal init gives orthonormal weights and zero biases; the clipped actor's std stays in bounds") {
  const SacConfig c = pytorch_sac_config();
  Rng init(71);
  Sac sac(kFeature, kActions, c, init);
  for (const char* name : {"actor", "q1", "q2", "q1_target"}) {
    const auto params = group(sac, name);
    for (size_t k = 0; k < params.size(); k += 2) {
      const nn::Tensor& w = params[k]->value;
      const int64_t rows = w.shape()[0], cols = w.shape()[1];
      // The smaller Gram matrix is the identity: W W^T when rows <= cols, W^T W otherwise.
      const bool wide = rows <= cols;
      const int64_t n = wide ? rows : cols, len = wide ? cols : rows;
      for (int64_t i = 0; i < n; ++i)
        for (int64_t j = 0; j < n; ++j) {
          double dot = 0;
          for (int64_t l = 0; l < len; ++l)
            dot += wide ? double(w[i * cols + l]) * w[j * cols + l] : double(w[l * cols + i]) * w[l * cols + j];
          CHECK(dot == doctest::Approx(i == j ? 1.0 : 0.0).epsilon(1e-5).scale(1.0));
        }
      for (float b : params[k + 1]->value.span()) CHECK(b == 0.0f);
    }
  }
  nn::Tape tape;
  const std::vector<float> extreme = {100, -100, 50, -100, 100, -50};
  const dn::model::Gaussian d = sac.actor().distribution(tape.constant(nn::Shape{2, kFeature}, extreme));
  for (int64_t i = 0; i < d.std.numel(); ++i) {
    CHECK(d.std.data()[i] >= std::exp(-5.0f) * 0.9999f);
    CHECK(d.std.data()[i] <= std::exp(2.0f) * 1.0001f);
  }
}

// orthogonal_fill as first written: Gram-Schmidt in place on the row-major draws (strided columns).
std::vector<float> orthogonal_in_place(int64_t rows, int64_t cols, Rng& rng) {
  std::vector<double> g(static_cast<size_t>(rows * cols));
  for (double& v : g) v = rng.normal();
  const bool wide = rows < cols;
  const int64_t n = wide ? cols : rows, m = wide ? rows : cols;
  const auto at = [&](int64_t i, int64_t j) -> double& { return g[static_cast<size_t>(wide ? j * cols + i : i * cols + j)]; };
  for (int64_t j = 0; j < m; ++j) {
    for (int pass = 0; pass < 2; ++pass)
      for (int64_t l = 0; l < j; ++l) {
        double dot = 0;
        for (int64_t i = 0; i < n; ++i) dot += at(i, l) * at(i, j);
        for (int64_t i = 0; i < n; ++i) at(i, j) -= dot * at(i, l);
      }
    double norm = 0;
    for (int64_t i = 0; i < n; ++i) norm += at(i, j) * at(i, j);
    norm = std::sqrt(norm);
    for (int64_t i = 0; i < n; ++i) at(i, j) /= norm;
  }
  return std::vector<float>(g.begin(), g.end());
}

TEST_CASE("sac: orthogonal_fill gives the bits of Gram-Schmidt in place, and a 1024 x 1024 weight in seconds") {
  for (const auto& [rows, cols] : {std::pair<int64_t, int64_t>{7, 5}, {5, 7}, {40, 40}, {3, 64}, {64, 3}, {1, 9}}) {
    Rng a(91), b(91);
    nn::Tensor w(nn::Shape{rows, cols});
    dn::agent::orthogonal_fill(w, a);
    const std::vector<float> expected = orthogonal_in_place(rows, cols, b);
    CHECK(std::memcmp(w.data(), expected.data(), expected.size() * sizeof(float)) == 0);
  }
  // The paper's state-SAC layers (2 x 1024): the in-place walk took about 35 s per such weight.
  Rng rng(92);
  nn::Tensor big(nn::Shape{1024, 1024});
  const auto t0 = std::chrono::steady_clock::now();
  dn::agent::orthogonal_fill(big, rng);
  CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < 10.0);
  double dot01 = 0, norm0 = 0;
  for (int64_t i = 0; i < 1024; ++i) dot01 += double(big[i * 1024]) * big[i * 1024 + 1], norm0 += double(big[i * 1024]) * big[i * 1024];
  CHECK(dot01 == doctest::Approx(0.0).scale(1.0).epsilon(1e-5));
  CHECK(norm0 == doctest::Approx(1.0).epsilon(1e-5));
}

TEST_CASE("sac: two agents from one seed stay bitwise equal over 3 updates") {
  for (const SacConfig& c : {tiny_config(), pytorch_sac_config()}) {
    Rng init_a(81), init_b(81), data(82), rng_a(83), rng_b(83);
    Sac a(kFeature, kActions, c, init_a), b(kFeature, kActions, c, init_b);
    nn::Tape tape_a, tape_b;
    for (int k = 0; k < 3; ++k) {
      const Batch batch = random_batch(kCount, kFeature, kActions, data);
      const SacTerms ta = a.update(tape_a, batch.view(), rng_a), tb = b.update(tape_b, batch.view(), rng_b);
      CHECK(ta.q_loss == tb.q_loss);
      CHECK(ta.actor_loss == tb.actor_loss);
    }
    const auto ga = a.parameter_groups(), gb = b.parameter_groups();
    for (size_t k = 0; k < ga.size(); ++k) CHECK(bitwise_equal(values_of(ga[k].second), values_of(gb[k].second)));
    Rng other_init(84);
    Sac c_other(kFeature, kActions, c, other_init);  // and a different seed does differ
    CHECK_FALSE(bitwise_equal(values_of(group(a, "actor")), values_of(group(c_other, "actor"))));
  }
}

// A contextual one-step bandit: context c in [-1, 1], reward -(a - 0.6 c)^2, every transition terminal.
// Q must learn the reward surface and the actor its argmax from uniformly random logged actions.
TEST_CASE("sac: learns a contextual bandit's best action") {
  for (const bool state_sac : {false, true}) {
    CAPTURE(state_sac);
    SacConfig c = state_sac ? pytorch_sac_config() : SacConfig{};
    c.hidden = c.actor_hidden = 32;
    c.q_layers = c.actor_layers = 2;
    c.actor_lr = c.q_lr = c.alpha_lr = 3e-3;
    c.init_alpha = 0.1;
    c.target_entropy = -3;  // narrow: the mean action should sit on the optimum
    Rng init(91), data(92), rng(93);
    Sac sac(1, 1, c, init);
    nn::Tape tape;
    const int64_t count = 128;
    const std::vector<float> column(count);
    Batch b{count, 1, 1, column, column, column, column, std::vector<float>(count, 0.0f)};
    const auto start = std::chrono::steady_clock::now();
    for (int k = 0; k < 400; ++k) {
      for (int64_t i = 0; i < count; ++i) {
        b.obs[i] = static_cast<float>(data.uniform(-1, 1));
        b.next_obs[i] = static_cast<float>(data.uniform(-1, 1));
        b.action[i] = static_cast<float>(data.uniform(-1, 1));
        b.reward[i] = -std::pow(b.action[i] - 0.6f * b.obs[i], 2.0f);
      }
      sac.update(tape, b.view(), rng);
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    MESSAGE("400 bandit updates: " << seconds << " s");
    const std::vector<float> contexts = {-0.8f, -0.3f, 0.0f, 0.4f, 0.9f};
    const dn::model::Gaussian d = sac.actor().distribution(tape.constant(nn::Shape{5, 1}, contexts));
    for (int64_t i = 0; i < 5; ++i) {
      const double action = std::tanh(d.mean.data()[i]);
      CAPTURE(contexts[i]);
      CHECK(std::abs(action - 0.6 * contexts[i]) < 0.1);
    }
  }
}

// Not run by default (`agent_test -tce='*timing*' --no-skip`): one latent-SAC update at the paper's size.
TEST_CASE("sac: timing of one update at feature 140, A 6, count 2450, hidden 400, 1 thread" * doctest::skip()) {
  nn::set_num_threads(1);
  Rng init(1), data(2), rng(3);
  Sac sac(140, 6, SacConfig{}, init);
  const Batch b = random_batch(2450, 140, 6, data);
  nn::Tape tape;
  for (int k = 0; k < 2; ++k) sac.update(tape, b.view(false), rng);  // warm the arenas
  const int updates = 10;
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < updates; ++k) sac.update(tape, b.view(false), rng);
  const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / updates;
  MESSAGE("one SAC update: " << ms << " ms");
}
