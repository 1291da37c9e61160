// Latent SAC (policy.kind = sac) against the SAC core on hand-built transitions, with a test double of
// the world-model family: the learner must take states, actions, rewards and next states from the
// right rows of a trained batch's posterior.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "agent/acting.h"
#include "agent/actor_critic.h"
#include "agent/latent_sac.h"
#include "agent/policy_learner.h"
#include "core/error.h"
#include "nn/ops.h"

namespace {

using dn::Rng;
using dn::nn::Var;

// A family whose signal is what the test gives and whose reward head is 2 * sum(signal) + 1, so
// rewards can be computed by hand. Everything a policy learner does not use fails loudly.
class DoubleFamily final : public dn::model::WorldModelFamily {
 public:
  DoubleFamily(int64_t signal, int64_t actions) : groups_{{"signal", signal}, {"noise", 2}}, actions_(actions) {}
  const char* family() const override { return "double"; }
  const char* kind() const override { return "double"; }
  const std::vector<dn::model::FeatureGroup>& feature_groups() const override { return groups_; }
  int image_size() const override { return 8; }
  int64_t action_dim() const override { return actions_; }
  dn::model::ModelStep step(dn::nn::Tape&, const dn::model::SequenceBatch&, Rng&, bool) override { unused(); }
  Var imagine_step(Var, Var, Rng&) const override { unused(); }
  Var reward(Var signal) const override { return dn::nn::sum(signal, 1, true) * 2.0f + 1.0f; }
  std::vector<dn::nn::Parameter*> imagination_parameters() const override { return {}; }
  std::unique_ptr<dn::model::FilterState> start_episode(dn::model::FilterScope) const override { unused(); }
  void filter(dn::model::FilterState&, const uint8_t*, const float*, int64_t, bool, dn::nn::Tape&, Rng&,
              float*) const override {
    unused();
  }
  void decode(const float*, int64_t, uint8_t*) const override { unused(); }
  const dn::model::Encoder& encoder() const override { unused(); }
  std::vector<dn::nn::Parameter*> parameters() const override { return {}; }
  std::vector<std::pair<std::string, dn::nn::Adam*>> optimizers() override { return {}; }

 private:
  [[noreturn]] static void unused() { dn::fail(DN_EINTERNAL, "not used by a policy learner"); }
  std::vector<dn::model::FeatureGroup> groups_;
  int64_t actions_;
};

dn::agent::PolicyConfig small_sac() {
  dn::agent::PolicyConfig c;
  c.kind = "sac";
  c.sac.hidden = 8, c.sac.q_layers = 2, c.sac.actor_hidden = 8, c.sac.actor_layers = 2;
  return c;
}

}  // namespace

TEST_CASE("latent SAC: transitions are (s_t, a_t, r(s_{t+1}), s_{t+1}) of the time-major posterior") {
  constexpr int64_t T = 4, B = 3, F = 5, A = 2;
  const DoubleFamily family(F, A);
  std::vector<float> signal(T * B * F), actions(T * B * A);
  Rng data(1);
  for (float& v : signal) v = static_cast<float>(data.uniform(-1, 1));
  for (float& v : actions) v = static_cast<float>(data.uniform(-1, 1));

  Rng init_a(7), init_b(7);
  auto learner = dn::agent::make_policy_learner(small_sac(), &family, F, A, init_a);
  CHECK(std::string(learner->kind()) == "sac");
  dn::agent::Sac reference(F, A, small_sac().sac, init_b);

  // By hand: row t * B + b of the signal is (t, b); a_t is row t + 1 of the batch's actions.
  const int64_t n = (T - 1) * B;
  std::vector<float> obs, next, act, reward;
  for (int64_t t = 0; t + 1 < T; ++t)
    for (int64_t b = 0; b < B; ++b) {
      const float* s = &signal[(t * B + b) * F];
      const float* s1 = &signal[((t + 1) * B + b) * F];
      obs.insert(obs.end(), s, s + F);
      next.insert(next.end(), s1, s1 + F);
      act.insert(act.end(), &actions[((t + 1) * B + b) * A], &actions[((t + 1) * B + b) * A] + A);
      float sum = 0;
      for (int64_t i = 0; i < F; ++i) sum += s1[i];
      reward.push_back(2.0f * sum + 1.0f);
    }
  dn::nn::Tape tape;
  {
    // The reward head's own arithmetic on the hand-picked next states (float sums differ by order).
    const Var r = family.reward(tape.constant(dn::nn::Shape{n, F}, next));
    for (int64_t i = 0; i < n; ++i) CHECK(r.data()[i] == doctest::Approx(reward[i]).epsilon(1e-6));
    reward.assign(r.data(), r.data() + n);
  }
  for (int update = 0; update < 3; ++update) {
    Rng noise_a(100 + update), noise_b(100 + update);
    const dn::model::Metrics m = learner->update(tape, dn::agent::PolicyBatch{T, B, signal.data(), actions.data()}, noise_a);
    const dn::agent::SacTerms r =
        reference.update(tape, dn::agent::Transitions{n, obs.data(), act.data(), reward.data(), next.data(), nullptr}, noise_b);
    std::map<std::string, double> got(m.begin(), m.end());
    CHECK(got.at("policy/q_loss") == r.q_loss);  // bit for bit: the same transitions in the same order
    CHECK(got.at("policy/actor_loss") == r.actor_loss);
    CHECK(got.at("policy/target_mean") == r.target_mean);
    CHECK(got.at("policy/reward") == doctest::Approx([&] {
            double s = 0;
            for (float v : reward) s += v;
            return s / n;
          }()));
  }
  // The same parameters after the updates, group by group.
  const auto groups = learner->parameter_groups();
  const auto expected = reference.parameter_groups();
  REQUIRE(groups.size() == expected.size());
  for (size_t g = 0; g < groups.size(); ++g)
    for (size_t i = 0; i < groups[g].second.size(); ++i) {
      const auto& a = groups[g].second[i]->value;
      const auto& b = expected[g].second[i]->value;
      CHECK(std::vector<float>(a.data(), a.data() + a.numel()) == std::vector<float>(b.data(), b.data() + b.numel()));
    }
  CHECK_THROWS(learner->update(tape, dn::agent::PolicyBatch{1, B, signal.data(), actions.data()}, init_a));
}

TEST_CASE("state SAC: the learner without a world model drives a 1-D point mass to the origin") {
  // x' = clip(x + 0.2 a, -1, 1), r = -|x'|, episodes of 25 steps from x0 ~ U(-1, 1): the optimal policy
  // pushes toward 0 at full speed, then holds. The state-SAC settings of `--model state` (clipped-log-std
  // actor, ReLU, summed Q losses, the alpha-form temperature loss), small nets; env rewards from the batch.
  dn::agent::PolicyConfig c = small_sac();
  c.sac.hidden = c.sac.actor_hidden = 64;
  c.sac.q_layers = c.sac.actor_layers = 2;
  c.sac.activation = dn::nn::MlpActivation::relu;
  c.sac.actor_kind = dn::agent::SacConfig::ActorKind::tanh_normal_clipped_log_std;
  c.sac.q_loss_half = false;
  c.sac.alpha_loss_uses_log_alpha = false;
  c.sac.official_target_logprob = false;
  c.sac.actor_lr = c.sac.q_lr = c.sac.alpha_lr = 1e-3;
  c.sac.discount = 0.9;
  c.sac.init_alpha = 0.1;
  Rng init(5), rng(6), noise(7);
  auto learner = dn::agent::make_policy_learner(c, nullptr, 1, 1, init);
  CHECK_THROWS(dn::agent::make_policy_learner(dn::agent::PolicyConfig{}, nullptr, 1, 1, init));  // backprop needs a model
  auto step = [](float x, float a) { return std::clamp(x + 0.2f * a, -1.0f, 1.0f); };
  // Transitions as chunks of 2: state, a_0 in row 1 of the actions, r_1 in row 1 of the rewards.
  std::vector<float> xs, as, rs;  // per transition: x, x', a, r
  dn::nn::Tape tape;
  dn::agent::ActingState acting;
  constexpr int kBatch = 64;
  std::vector<float> signal(2 * kBatch), actions(2 * kBatch), rewards(2 * kBatch);
  for (int episode = 0; episode < 60; ++episode) {
    float x = static_cast<float>(rng.uniform(-1, 1));
    acting.reset(1);
    for (int t = 0; t < 25; ++t) {
      float a = 0;
      if (episode < 4)
        a = static_cast<float>(rng.uniform(-1, 1));
      else
        dn::agent::act_on_state(*learner, acting, &x, 1, dn::agent::ActionMode::Sample, 0.0, tape, rng, &a);
      const float next = step(x, a);
      xs.insert(xs.end(), {x, next});
      as.push_back(a);
      rs.push_back(-std::fabs(next));
      x = next;
    }
    if (episode < 3) continue;
    for (int u = 0; u < 25; ++u) {  // one update per env step
      for (int b = 0; b < kBatch; ++b) {
        const size_t i = static_cast<size_t>(rng.below(as.size()));
        signal[b] = xs[2 * i], signal[kBatch + b] = xs[2 * i + 1];
        actions[kBatch + b] = as[i];
        rewards[kBatch + b] = rs[i];
      }
      learner->update(tape, dn::agent::PolicyBatch{2, kBatch, signal.data(), actions.data(), rewards.data()}, noise);
    }
  }
  // The mean action from both sides: 10 steps reach the origin from +-0.9 and stay near it.
  for (float x0 : {-0.9f, 0.9f, 0.3f}) {
    float x = x0;
    acting.reset(1);
    for (int t = 0; t < 15; ++t) {
      float a = 0;
      dn::agent::act_on_state(*learner, acting, &x, 1, dn::agent::ActionMode::Mean, 0.0, tape, rng, &a);
      x = step(x, a);
    }
    INFO("from " << x0);
    CHECK(std::fabs(x) < 0.1f);
  }
}
