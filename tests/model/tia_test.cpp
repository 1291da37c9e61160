// TIA (model/tia.h, model/tia_family.h; tia.md): sizes, the mask composition, the loss terms, the
// adversarial head's inner steps, the direction of the adversarial term and the routing of each loss's
// gradient to its optimiser group, checked against finite differences.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <string>

#include "core/rng.h"
#include "model/tia_family.h"
#include "nn/distributions.h"

using namespace dn::model;

namespace {

int64_t count_prefix(const TiaNetwork& m, const std::string& prefix) {
  int64_t n = 0;
  for (const auto* p : m.parameters())
    if (p->name.rfind(prefix, 0) == 0) n += p->value.numel();
  return n;
}

FamilyConfig tiny_config() {
  FamilyConfig f;
  f.kind = "tia";
  WorldModelConfig& c = f.network;
  c.sizes = {16, 4, 12, 3, 0, 0, true};
  c.action_dim = 2;
  c.embedding_size = 32;
  c.cnn_depth = 4;
  c.decoder_hidden = 32;
  c.reward_hidden = 16;
  return f;
}

SequenceBatch random_batch(int64_t T, int64_t B, int64_t A, uint64_t seed) {
  dn::Rng rng(seed);
  SequenceBatch b;
  b.time = T, b.batch = B;
  b.images.resize(static_cast<size_t>(T * B * 3 * 64 * 64));
  for (auto& v : b.images) v = static_cast<float>(rng.uniform() - 0.5);
  b.actions.resize(static_cast<size_t>(T * B * A));
  for (auto& v : b.actions) v = static_cast<float>(2 * rng.uniform() - 1);
  b.rewards.resize(static_cast<size_t>(T * B));
  for (auto& v : b.rewards) v = static_cast<float>(rng.uniform());
  return b;
}

std::map<std::string, double> terms_of(const ModelStep& s) { return {s.terms.begin(), s.terms.end()}; }

// Loss terms of the batch under a fixed posterior noise stream, without an update.
std::map<std::string, double> evaluate(TiaFamily& f, const SequenceBatch& b, uint64_t noise_seed) {
  dn::nn::Tape tape;
  dn::Rng rng(noise_seed);
  return terms_of(f.step(tape, b, rng, false));
}

std::vector<float> values_of(const std::vector<dn::nn::Parameter*>& ps) {
  std::vector<float> v;
  for (const auto* p : ps) v.insert(v.end(), p->value.data(), p->value.data() + p->value.numel());
  return v;
}

}  // namespace

TEST_CASE("tia: the Denoised MDP paper's TIA sizes give its parameter counts (tia.md §9.2, reacher A = 2)") {
  dn::Rng init(0);
  WorldModelConfig c;  // 64 x 64, reward heads 400 wide
  c.action_dim = 2;
  c.sizes = {120, 20, 120, 20, 0, 0, true};
  c.embedding_size = 490;
  c.decoder_hidden = 490;
  c.cnn_depth = 24;
  TiaNetwork m(c, init);
  CHECK(count_prefix(m, "task_transition.") == 187400);
  CHECK(count_prefix(m, "distractor_transition.") == 187400);
  CHECK(count_prefix(m, "task_encoder.") == 765394);
  CHECK(count_prefix(m, "distractor_encoder.") == 765394);
  CHECK(count_prefix(m, "task_decoder.") == 1407120);
  CHECK(count_prefix(m, "distractor_decoder.") == 1407120);
  CHECK(count_prefix(m, "distractor_only_decoder.") == 1404525);
  CHECK(count_prefix(m, "mask.") == 7);
  CHECK(count_prefix(m, "task_reward.") == 217201);
  CHECK(count_prefix(m, "adversarial_reward.") == 217201);
  // + actor 539,204 + value 377,601 = 7,475,567 (checked with the policy in the trainer's tests)
  CHECK(m.parameter_count() == 6558762);
}

TEST_CASE("tia: the mask weighs the task image, mu = m mu+ + (1 - m) mu-, m = sigmoid(conv1x1([c+, c-]))") {
  dn::Rng init(1), data(2);
  FamilyConfig f = tiny_config();
  TiaNetwork m(f.network, init);
  dn::nn::Tape tape;
  std::vector<float> ft(3 * 20), fd(3 * 15);
  for (auto& v : ft) v = static_cast<float>(data.normal());
  for (auto& v : fd) v = static_cast<float>(data.normal());
  const auto a = tape.constant(dn::nn::Shape{3, 20}, ft), b = tape.constant(dn::nn::Shape{3, 15}, fd);

  SUBCASE("composition, element by element") {
    const TiaImages img = m.compose(a, b);
    REQUIRE(img.mask.shape() == dn::nn::Shape{3, 1, 64, 64});
    REQUIRE(img.joint.shape() == dn::nn::Shape{3, 3, 64, 64});
    double worst = 0, mask_min = 1, mask_max = 0;
    for (int64_t n = 0; n < 3; ++n)
      for (int64_t ch = 0; ch < 3; ++ch)
        for (int64_t p = 0; p < 64 * 64; ++p) {
          const int64_t i = (n * 3 + ch) * 4096 + p;
          const double mk = img.mask.data()[n * 4096 + p];
          const double want = mk * img.task.data()[i] + (1 - mk) * img.distractor.data()[i];
          worst = std::max(worst, std::abs(want - img.joint.data()[i]));
          mask_min = std::min(mask_min, mk), mask_max = std::max(mask_max, mk);
        }
    CHECK(worst < 1e-6);
    CHECK(mask_min > 0);
    CHECK(mask_max < 1);
    CHECK(mask_max - mask_min > 1e-4);  // the mask depends on the pixel
  }
  SUBCASE("zero mask weights: m = sigmoid(bias) everywhere; bias +-30 picks one stream") {
    std::fill_n(m.mask.weight.value.data(), 6, 0.0f);
    m.mask.bias.value.data()[0] = 0.5f;
    TiaImages img = m.compose(a, b);
    for (int64_t i = 0; i < img.mask.numel(); i += 97) CHECK(img.mask.data()[i] == doctest::Approx(1 / (1 + std::exp(-0.5))));
    m.mask.bias.value.data()[0] = 30.0f;
    img = m.compose(a, b);
    for (int64_t i = 0; i < img.joint.numel(); i += 101) CHECK(img.joint.data()[i] == doctest::Approx(img.task.data()[i]).epsilon(1e-6));
    m.mask.bias.value.data()[0] = -30.0f;
    img = m.compose(a, b);
    for (int64_t i = 0; i < img.joint.numel(); i += 101)
      CHECK(img.joint.data()[i] == doctest::Approx(img.distractor.data()[i]).epsilon(1e-6));
  }
}

TEST_CASE("tia: loss terms, L_task = max(KL+, 3) - LL_joint - LL_r+, L_dis = max(KL-, 3) + 20000 LL_r- - LL_joint - 1.5 LL_only") {
  dn::Rng init(3);
  TiaFamily f(tiny_config(), init);
  const SequenceBatch b = random_batch(4, 3, 2, 4);
  auto t = evaluate(f, b, 5);
  const double D = 3 * 64 * 64, log_2pi = std::log(2 * std::numbers::pi);
  // Unit-variance Gaussian NLLs from their squared errors, constants included.
  CHECK(t["loss/obs"] == doctest::Approx(0.5 * t["mse/obs"] * D + 0.5 * D * log_2pi).epsilon(1e-5));
  CHECK(t["loss/reward"] == doctest::Approx(0.5 * t["mse/reward"] + 0.5 * log_2pi).epsilon(1e-5));
  CHECK(t["loss/reward_adversary"] == doctest::Approx(0.5 * t["mse/reward_adversary"] + 0.5 * log_2pi).epsilon(1e-5));
  CHECK(t["loss/obs_only"] > 0.5 * D * log_2pi);
  // Free nats clamp each branch's batch-mean KL at 3 (both under 3 at initialisation).
  REQUIRE(t["loss/kl_x"] < 3);
  REQUIRE(t["loss/kl_y"] < 3);
  CHECK(t["loss/task"] == doctest::Approx(3 + t["loss/obs"] + t["loss/reward"]).epsilon(1e-6));
  CHECK(t["loss/distractor"] ==
        doctest::Approx(3 - 20000 * t["loss/reward_adversary"] + t["loss/obs"] + 1.5 * t["loss/obs_only"]).epsilon(1e-6));
  CHECK(t["loss/total"] == doctest::Approx(t["loss/task"] + t["loss/distractor"]).epsilon(1e-6));

  // Without free nats the KLs enter unclamped.
  FamilyConfig c = tiny_config();
  c.tia.free_nats = 0;
  c.tia.kl_scale = 2;
  dn::Rng init2(3);
  TiaFamily g(c, init2);
  auto u = evaluate(g, b, 5);
  CHECK(u["loss/kl_x"] == doctest::Approx(t["loss/kl_x"]));
  CHECK(u["loss/task"] == doctest::Approx(2 * u["loss/kl_x"] + u["loss/obs"] + u["loss/reward"]).epsilon(1e-6));
}

TEST_CASE("tia: the adversarial head's inner steps move only its own parameters and lower its NLL") {
  FamilyConfig c = tiny_config();
  c.lr = 0;  // the task, distractor and decode Adams stand still; only the adversary's (reward_lr) moves
  c.tia.reward_opt_iters = 10;
  dn::Rng init(6);
  TiaFamily f(c, init);
  const SequenceBatch b = random_batch(4, 3, 2, 7);
  const double before = evaluate(f, b, 8)["loss/reward_adversary"];
  std::vector<dn::nn::Parameter*> adversary, others;
  for (auto* p : f.parameters()) (p->name.rfind("adversarial_reward.", 0) == 0 ? adversary : others).push_back(p);
  const std::vector<float> adversary0 = values_of(adversary), others0 = values_of(others);
  dn::nn::Tape tape;
  dn::Rng rng(8);
  auto stepped = terms_of(f.step(tape, b, rng, true));
  CHECK(values_of(others) == others0);
  CHECK(values_of(adversary) != adversary0);
  CHECK(stepped["loss/reward_adversary"] < before);  // evaluated after the inner steps
  CHECK(evaluate(f, b, 8)["loss/reward_adversary"] == doctest::Approx(stepped["loss/reward_adversary"]));
  CHECK(f.optimizers()[3].first == "adversary_adam");
  CHECK(f.optimizers()[3].second->steps() == 10);
}

TEST_CASE("tia: the distractor's update raises the adversary's reward NLL (it minimises +lambda LL_r-)") {
  FamilyConfig c = tiny_config();
  c.lr = 1e-3;
  c.tia.reward_opt_iters = 20;
  c.tia.adversarial_scale = 1e6;  // the distractor group's step follows the adversarial term
  dn::Rng init(9);
  TiaFamily f(c, init);
  const SequenceBatch b = random_batch(4, 3, 2, 10);
  dn::nn::Tape tape;
  dn::Rng rng(11);
  const double fitted = terms_of(f.step(tape, b, rng, true))["loss/reward_adversary"];  // after the head's 20 steps
  // Same posterior noise, no further head steps: only the distractor branch moved the head's input.
  const double after = evaluate(f, b, 11)["loss/reward_adversary"];
  CHECK(after > fitted);
}

// L_task and L_dis of tia.md §5.2 built here from the network's modules, on a tape of their own, with
// the posterior noise drawn in the family's order (task then distractor at each step).
struct ReferenceLosses {
  dn::nn::Var task, distractor;
};
ReferenceLosses reference_losses(const TiaNetwork& m, dn::nn::Tape& tape, const SequenceBatch& b, dn::Rng& rng,
                                 float adversarial_scale, float recon_scale) {
  using dn::nn::Shape;
  using dn::nn::Var;
  const WorldModelConfig& c = m.config();
  const int64_t T = b.time, B = b.batch, N = T * B, A = c.action_dim;
  const Var images = tape.constant(Shape{N, 3, 64, 64}, b.images);
  const Var actions = tape.constant(Shape{T, B, A}, b.actions);
  const Var rewards = tape.constant(Shape{N, 1}, b.rewards);
  const Var et = dn::nn::reshape(m.task_encoder(images), Shape{T, B, c.embedding_size});
  const Var ed = dn::nn::reshape(m.distractor_encoder(images), Shape{T, B, c.embedding_size});
  LatentState st = m.task_transition.initial_state(tape, B), sd = m.distractor_transition.initial_state(tape, B);
  std::vector<Var> kt, kd, ft, fd;
  for (int64_t t = 0; t < T; ++t) {
    StepDistributions a, d;
    st = m.task_transition.observe_step(st, dn::nn::select(actions, 0, t), dn::nn::select(et, 0, t), rng, a);
    sd = m.distractor_transition.observe_step(sd, dn::nn::select(actions, 0, t), dn::nn::select(ed, 0, t), rng, d);
    kt.push_back(dn::nn::normal_kl_sum(a.post_x.mean, a.post_x.std, a.prior_x.mean, a.prior_x.std));
    kd.push_back(dn::nn::normal_kl_sum(d.post_x.mean, d.post_x.std, d.prior_x.mean, d.prior_x.std));
    ft.push_back(x_feature(st));
    fd.push_back(x_feature(sd));
  }
  const Var f_task = dn::nn::concat(ft, 0), f_dist = dn::nn::concat(fd, 0);
  // The constants of the log-likelihoods do not change a gradient: left out.
  const Var joint = m.compose(f_task, f_dist).joint;
  const Var nll_joint = dn::nn::squared_distance(joint, images) * static_cast<float>(0.5 / N);
  const Var nll_only = dn::nn::squared_distance(m.distractor_only_decoder(f_dist), images) * static_cast<float>(0.5 / N);
  const Var nll_r = dn::nn::squared_distance(m.task_reward(f_task), rewards) * static_cast<float>(0.5 / N);
  const Var nll_adv = dn::nn::squared_distance(m.adversarial_reward(f_dist), rewards) * static_cast<float>(0.5 / N);
  const Var kl_t = dn::nn::clamp_min(dn::nn::mean(dn::nn::stack(kt, 0)), 3.0f);
  const Var kl_d = dn::nn::clamp_min(dn::nn::mean(dn::nn::stack(kd, 0)), 3.0f);
  return {kl_t + nll_joint + nll_r, kl_d - nll_adv * adversarial_scale + nll_joint + nll_only * recon_scale};
}

std::vector<float> grads_of(const std::vector<dn::nn::Parameter*>& ps) {
  std::vector<float> g;
  for (const auto* p : ps) g.insert(g.end(), p->grad.data(), p->grad.data() + p->grad.numel());
  return g;
}

TEST_CASE("tia: each group gets its own loss's gradient (task: L_task, distractor: L_dis, decoders: L_task + L_dis)") {
  // The gradients the family's one backward leaves in the parameters (lr 0, no clipping, no inner steps)
  // against separate backwards of the two losses built independently above (tia.md §5.4).
  FamilyConfig c = tiny_config();
  c.lr = 0;
  c.grad_clip = 1e12;
  c.tia.reward_opt_iters = 0;
  // The shared -LL_joint then weighs enough in each group's gradient for the wrong loss to show: no
  // reward to fit (the reward heads' outputs are near 0), a small adversarial weight and a smaller
  // distractor-only reconstruction (both loss terms reach only the distractor branch).
  c.tia.adversarial_scale = 0.5;
  c.tia.distractor_recon_scale = 0.1;
  dn::Rng init(12);
  TiaFamily f(c, init);
  SequenceBatch b = random_batch(3, 2, 2, 13);
  std::fill(b.rewards.begin(), b.rewards.end(), 0.0f);
  const TiaNetwork& m = f.network();
  std::map<std::string, std::vector<dn::nn::Parameter*>> groups;
  for (auto* p : m.parameters()) {
    const std::string& n = p->name;
    const std::string group = n.rfind("task_decoder.", 0) == 0 || n.rfind("distractor_decoder.", 0) == 0 || n.rfind("mask.", 0) == 0
                                  ? "decode"
                              : n.rfind("task_", 0) == 0             ? "task"
                              : n.rfind("adversarial_reward.", 0) == 0 ? "adversary"
                                                                       : "distractor";
    groups[group].push_back(p);
  }
  REQUIRE(groups.size() == 4);
  // Reference: d L_task, d L_dis and d (L_task + L_dis) for every parameter.
  std::map<std::string, std::vector<float>> want;
  for (const char* loss : {"task", "distractor", "total"}) {
    for (auto* p : m.parameters()) std::fill_n(p->grad.data(), p->grad.numel(), 0.0f);
    dn::nn::Tape tape;
    dn::Rng rng(14);
    const ReferenceLosses r = reference_losses(m, tape, b, rng, static_cast<float>(c.tia.adversarial_scale),
                                              static_cast<float>(c.tia.distractor_recon_scale));
    tape.backward(std::string(loss) == "task" ? r.task : std::string(loss) == "distractor" ? r.distractor : r.task + r.distractor);
    for (const char* g : {"task", "distractor", "decode"}) want[std::string(loss) + "/" + g] = grads_of(groups[g]);
  }
  for (auto* p : m.parameters()) std::fill_n(p->grad.data(), p->grad.numel(), 0.0f);
  dn::nn::Tape tape;
  dn::Rng rng(14);
  f.step(tape, b, rng, true);
  auto relative_error = [](const std::vector<float>& got, const std::vector<float>& ref) {
    double num = 0, den = 0;
    for (size_t i = 0; i < got.size(); ++i) num += (got[i] - ref[i]) * double(got[i] - ref[i]), den += ref[i] * double(ref[i]);
    return std::sqrt(num / std::max(den, 1e-30));
  };
  const std::pair<const char*, const char*> expected[3] = {{"task", "task"}, {"distractor", "distractor"}, {"decode", "total"}};
  for (const auto& [group, loss] : expected) {
    CAPTURE(std::string(group));
    const std::vector<float> got = grads_of(groups[group]);
    CHECK(relative_error(got, want[std::string(loss) + "/" + group]) < 1e-4);
  }
  // ... and not the gradient of another loss (the second copy of -LL_joint, or the first missing): on the
  // encoders and RSSMs, which the shared -LL_joint reaches through the features (the reward heads and the
  // distractor-only decoder, in the same groups, see one loss only).
  std::map<std::string, std::vector<dn::nn::Parameter*>> upstream;
  for (auto* p : m.parameters())
    for (const char* prefix : {"task_encoder.", "task_transition.", "distractor_encoder.", "distractor_transition."})
      if (p->name.rfind(prefix, 0) == 0) upstream[prefix[0] == 't' ? "task" : "distractor"].push_back(p);
  for (const char* group : {"task", "distractor"}) {
    CAPTURE(std::string(group));
    std::vector<float> got, own, other;
    size_t offset = 0;
    for (auto* p : groups[group]) {
      const bool keep = std::find(upstream[group].begin(), upstream[group].end(), p) != upstream[group].end();
      for (int64_t i = 0; i < p->grad.numel(); ++i, ++offset)
        if (keep) {
          got.push_back(p->grad.data()[i]);
          own.push_back(want[std::string(group) + "/" + group][offset]);
          other.push_back(want[std::string("total/") + group][offset]);
        }
    }
    REQUIRE(!got.empty());
    CHECK(relative_error(got, own) < 1e-4);
    CHECK(relative_error(got, other) > 0.05);
  }
  CHECK(grads_of(groups["adversary"]) == std::vector<float>(grads_of(groups["adversary"]).size(), 0.0f));  // frozen
}
