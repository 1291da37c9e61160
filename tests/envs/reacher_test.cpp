#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <set>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "envs/reacher/reacher.h"
#include "envs/registry.h"

using namespace dn::envs;

namespace {

// Compiled MuJoCo figures (envs_model_facts.md).
constexpr double kArmMass = 0.041887902, kHandMass = 0.035604717, kFingerMass = 0.0041887902;

struct Trajectory {
  std::vector<uint8_t> frames;
  std::vector<float> rewards;
};

Trajectory run(Environment& env, uint64_t action_seed, int steps) {
  dn::Rng rng(action_seed);
  Trajectory t;
  std::vector<uint8_t> obs(env.observation_size());
  env.reset(obs.data(), obs.size());
  t.frames.insert(t.frames.end(), obs.begin(), obs.end());
  for (int i = 0; i < steps; ++i) {
    const float a[2] = {static_cast<float>(rng.uniform(-1, 1)), static_cast<float>(rng.uniform(-1, 1))};
    t.rewards.push_back(static_cast<float>(env.step(a, 2, obs.data(), obs.size()).reward));
    t.frames.insert(t.frames.end(), obs.begin(), obs.end());
  }
  return t;
}

// Inverse kinematics to the target (the elbow branch closer to the current angles), then PD on the joint
// angles: the controller a learner has to discover, written from the state.
std::array<float, 2> reach_action(const double* s) {
  const double L = ReacherPhysics::kArmLength;
  const double r = std::min(std::hypot(s[6], s[7]), 2 * L - 1e-4);
  const double c = std::clamp((r * r - 2 * L * L) / (2 * L * L), -1.0, 1.0);
  const auto wrap = [](double a) { return std::remainder(a, 2 * M_PI); };
  double best = 1e9, q1 = 0, q2 = 0;
  for (const double sign : {1.0, -1.0}) {
    const double w = sign * std::acos(c);
    const double sh = std::atan2(s[7], s[6]) - std::atan2(L * std::sin(w), L + L * std::cos(w));
    const double cost = std::abs(wrap(sh - s[0])) + std::abs(w - s[1]);
    if (cost < best) best = cost, q1 = sh, q2 = w;
  }
  const auto pd = [](double error, double rate) { return static_cast<float>(std::clamp(8 * error - 0.8 * rate, -1.0, 1.0)); };
  return {pd(wrap(q1 - s[0]), s[4]), pd(q2 - s[1], s[5])};
}

}  // namespace

TEST_CASE("reacher physics: masses equal MuJoCo's compiled model") {
  ReacherPhysics p;
  CHECK(p.total_mass() == doctest::Approx(0.08168140899).epsilon(1e-9));
}

TEST_CASE("reacher physics: configuration, angles and finger forward kinematics") {
  ReacherPhysics p;
  for (const auto& [q1, q2] : {std::pair{0.0, 0.0}, std::pair{0.7, -1.2}, std::pair{-2.9, 2.5}, std::pair{3.1, -2.7}}) {
    CAPTURE(q1);
    CAPTURE(q2);
    p.set_configuration(q1, q2, 0.1, -0.05);
    CHECK(p.shoulder_angle() == doctest::Approx(q1));
    CHECK(p.wrist_angle() == doctest::Approx(q2));
    const auto f = p.finger_position();
    CHECK(f[0] == doctest::Approx(0.12 * std::cos(q1) + 0.12 * std::cos(q1 + q2)).epsilon(1e-9));
    CHECK(f[1] == doctest::Approx(0.12 * std::sin(q1) + 0.12 * std::sin(q1 + q2)).epsilon(1e-9));
    CHECK(f[2] == doctest::Approx(0.01));
    const auto d = p.finger_to_target();
    CHECK(d[0] == doctest::Approx(0.1 - f[0]));
    CHECK(d[1] == doctest::Approx(-0.05 - f[1]));
  }
}

TEST_CASE("reacher physics: first step from rest matches the two-link equations with implicit damping") {
  // M(q) qdot1 = h tau - h D qdot1 (semi-implicit Euler with implicit damping, as MuJoCo's Euler).
  const double m1 = kArmMass, lc1 = 0.06, I1 = 6.33136e-05, l1 = 0.12;
  const double m2 = kHandMass + kFingerMass;
  const double lc2 = (kHandMass * 0.05 + kFingerMass * 0.12) / m2;
  const double I2 = 3.91757e-05 + kHandMass * std::pow(0.05 - lc2, 2) + 1.67552e-07 + kFingerMass * std::pow(0.12 - lc2, 2);
  const double h = 0.02, c = 0.01;
  for (const double q2 : {0.0, 1.0, -2.0}) {
    for (const auto& [u1, u2] : {std::pair{1.0, 0.0}, std::pair{0.0, 1.0}, std::pair{-0.6, 0.8}}) {
      CAPTURE(q2);
      CAPTURE(u1);
      CAPTURE(u2);
      ReacherPhysics p;
      p.set_configuration(0.3, q2, 0.1, 0.1);
      p.step(u1, u2);
      const double M11 = I1 + I2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2 * l1 * lc2 * std::cos(q2)) + h * c;
      const double M12 = I2 + m2 * (lc2 * lc2 + l1 * lc2 * std::cos(q2));
      const double M22 = I2 + m2 * lc2 * lc2 + h * c;
      const double b1 = h * 0.05 * u1, b2 = h * 0.05 * u2;
      const double det = M11 * M22 - M12 * M12;
      const double v1 = (M22 * b1 - M12 * b2) / det, v2 = (M11 * b2 - M12 * b1) / det;
      CHECK(p.shoulder_velocity() == doctest::Approx(v1).epsilon(1e-6));
      CHECK(p.wrist_velocity() == doctest::Approx(v2).epsilon(1e-6));
      // Positions advance with the new velocity (semi-implicit Euler).
      CHECK(std::abs(p.shoulder_angle() - (0.3 + h * v1)) < 1e-5);
    }
  }
}

TEST_CASE("reacher physics: damping slows a spinning arm, the wrist stops at its limit") {
  ReacherPhysics p;
  p.set_configuration(0, 0, 0.1, 0.1);
  for (int i = 0; i < 50; ++i) p.step(1.0, 0.0);
  const double spinning = p.shoulder_velocity();
  CHECK(spinning > 1.0);
  for (int i = 0; i < 50; ++i) p.step(0.0, 0.0);
  CHECK(std::abs(p.shoulder_velocity()) < spinning);
  for (int i = 0; i < 500; ++i) p.step(0.0, 1.0);
  // Full torque into the limit: MuJoCo's soft limit settles about 5 mrad past it.
  CHECK(p.wrist_angle() > ReacherPhysics::kWristLimit);
  CHECK(p.wrist_angle() < ReacherPhysics::kWristLimit + 0.02);
  CHECK(std::abs(p.wrist_velocity()) < 1e-3);
}

TEST_CASE("reacher: the finger moves under a constant action, and the shoulder angle is continuous") {
  auto env = make_env("reacher_easy", 3);
  env->reset(nullptr, 0);
  double s0[8], s1[8];
  env->state(s0, 8);
  const float a[2] = {1.0f, 0.0f};
  for (int i = 0; i < 100; ++i) env->step(a, 2, nullptr, 0);
  env->state(s1, 8);
  // 100 agent steps of full shoulder torque spin the arm by more than a full turn; the unwrapped
  // angle keeps counting instead of jumping back by 2 pi.
  CHECK(s1[0] - s0[0] > 2 * M_PI);
  CHECK(s1[4] > 0.5);
  const double finger_moved = std::hypot((s1[6] - s1[2]) - (s0[6] - s0[2]), (s1[7] - s1[3]) - (s0[7] - s0[3]));
  CHECK(finger_moved > 0.01);
  CHECK(s1[6] == s0[6]);  // the target does not move
}

TEST_CASE("reacher: initial states are drawn as dm_control does") {
  auto env = make_env("reacher_easy", 11);
  double s[8];
  double max_abs_shoulder = 0;
  for (int episode = 0; episode < 200; ++episode) {
    env->reset(nullptr, 0);
    env->state(s, 8);
    CHECK(std::abs(s[0]) <= M_PI);
    CHECK(std::abs(s[1]) <= ReacherPhysics::kWristLimit);
    const double target_radius = std::hypot(s[6], s[7]);
    CHECK(target_radius >= 0.05 - 1e-12);
    CHECK(target_radius <= 0.20 + 1e-12);
    CHECK(s[4] == 0.0);
    CHECK(s[5] == 0.0);
    max_abs_shoulder = std::max(max_abs_shoulder, std::abs(s[0]));
  }
  CHECK(max_abs_shoulder > 2.5);  // the whole circle is covered
}

TEST_CASE("reacher: reward is 1 with the finger on the target, summed over the action repeat") {
  auto env = make_env("reacher_easy", 0);
  env->reset(nullptr, 0);
  auto& reacher = dynamic_cast<ReacherEasy&>(env->task());
  const double q1 = 0.4, q2 = -0.9;
  const double fx = 0.12 * std::cos(q1) + 0.12 * std::cos(q1 + q2), fy = 0.12 * std::sin(q1) + 0.12 * std::sin(q1 + q2);
  reacher.physics().set_configuration(q1, q2, fx + 0.03, fy);
  const float zero[2] = {0, 0};
  CHECK(env->step(zero, 2, nullptr, 0).reward == doctest::Approx(2.0));
  reacher.physics().set_configuration(q1, q2, fx + 0.07, fy);
  CHECK(env->step(zero, 2, nullptr, 0).reward == 0.0);
}

TEST_CASE("reacher env: a scripted reach-and-hold controller scores near 1000 on every target radius") {
  // Every dm_control target (0.05-0.20 from the base) must be reachable under the 0.05 N*m motors and
  // rewarded once the finger is on it; holding still does not score.
  auto env = make_env("reacher_easy_noiseless", 5);
  double s[8];
  double min_return = 1e9, max_radius = 0, still_total = 0;
  for (int episode = 0; episode < 20; ++episode) {
    env->reset(nullptr, 0);
    env->state(s, 8);
    max_radius = std::max(max_radius, std::hypot(s[6], s[7]));
    double ret = 0;
    for (int t = 0; t < 500; ++t) {
      env->state(s, 8);
      const auto a = reach_action(s);
      ret += env->step(a.data(), 2, nullptr, 0).reward;
    }
    min_return = std::min(min_return, ret);
  }
  auto still = make_env("reacher_easy_noiseless", 5);
  const float zero[2] = {0, 0};
  for (int episode = 0; episode < 20; ++episode) {
    still->reset(nullptr, 0);
    for (int t = 0; t < 500; ++t) still_total += still->step(zero, 2, nullptr, 0).reward;
  }
  CHECK(max_radius > 0.15);
  CHECK(min_return > 900);
  CHECK(still_total / 20 < 200);  // scores only where the finger starts on the target
}

TEST_CASE("reacher env: episodes truncate after 500 agent steps (1000 control steps)") {
  auto env = make_env("reacher_easy_noiseless", 1);
  const auto info = env->info();
  CHECK(info.max_episode_steps == 500);
  CHECK(info.action_repeat == 2);
  CHECK(info.control_timestep == doctest::Approx(0.02));
  env->reset(nullptr, 0);
  const float a[2] = {0.3f, -0.3f};
  StepOutcome r;
  for (int i = 0; i < 499; ++i) {
    r = env->step(a, 2, nullptr, 0);
    REQUIRE_FALSE(r.truncated);
  }
  r = env->step(a, 2, nullptr, 0);
  CHECK(r.truncated);
  CHECK_FALSE(r.terminated);
  CHECK(r.episode_step == 500);
  try {
    env->step(a, 2, nullptr, 0);
    FAIL("step after the end of an episode must fail");
  } catch (const dn::Error& e) {
    CHECK(e.status() == DN_ESTATE);
  }
  env->reset(nullptr, 0);
  CHECK(env->step(a, 2, nullptr, 0).episode_step == 1);
}

TEST_CASE("reacher env: same seed gives identical bytes and rewards; another seed differs") {
  auto a = make_env("reacher_easy", 42);
  auto b = make_env("reacher_easy", 42);
  auto c = make_env("reacher_easy", 43);
  const Trajectory ta = run(*a, 7, 100), tb = run(*b, 7, 100), tc = run(*c, 7, 100);
  CHECK(ta.frames == tb.frames);
  CHECK(ta.rewards == tb.rewards);
  CHECK(ta.frames != tc.frames);
}

TEST_CASE("reacher env: two envs stepped interleaved match the same envs stepped alone") {
  auto solo_a = make_env("reacher_easy", 5);
  auto solo_b = make_env("reacher_easy", 6);
  const Trajectory expect_a = run(*solo_a, 1, 60), expect_b = run(*solo_b, 2, 60);

  auto a = make_env("reacher_easy", 5);
  auto b = make_env("reacher_easy", 6);
  dn::Rng ra(1), rb(2);
  std::vector<uint8_t> oa(a->observation_size()), ob(b->observation_size());
  Trajectory ta, tb;
  a->reset(oa.data(), oa.size());
  b->reset(ob.data(), ob.size());
  ta.frames.insert(ta.frames.end(), oa.begin(), oa.end());
  tb.frames.insert(tb.frames.end(), ob.begin(), ob.end());
  for (int i = 0; i < 60; ++i) {
    const float xa[2] = {static_cast<float>(ra.uniform(-1, 1)), static_cast<float>(ra.uniform(-1, 1))};
    ta.rewards.push_back(static_cast<float>(a->step(xa, 2, oa.data(), oa.size()).reward));
    const float xb[2] = {static_cast<float>(rb.uniform(-1, 1)), static_cast<float>(rb.uniform(-1, 1))};
    tb.rewards.push_back(static_cast<float>(b->step(xb, 2, ob.data(), ob.size()).reward));
    ta.frames.insert(ta.frames.end(), oa.begin(), oa.end());
    tb.frames.insert(tb.frames.end(), ob.begin(), ob.end());
  }
  CHECK(ta.frames == expect_a.frames);
  CHECK(tb.frames == expect_b.frames);
  CHECK(ta.rewards == expect_a.rewards);
  CHECK(tb.rewards == expect_b.rewards);
}

TEST_CASE("reacher env: frames show the blue floor, the orange arm and the red target") {
  auto env = make_env("reacher_easy", 0);
  std::vector<uint8_t> obs(env->observation_size());
  env->reset(obs.data(), obs.size());
  std::set<uint32_t> colours;
  int blue = 0, orange = 0, reddish = 0;
  for (size_t i = 0; i < obs.size(); i += 3) {
    const int r = obs[i], g = obs[i + 1], b = obs[i + 2];
    colours.insert(r << 16 | g << 8 | b);
    if (b > r + 40 && b > g + 40) ++blue;
    if (r > 150 && g > 90 && g < r - 30 && b < g - 20) ++orange;
    if (r > 150 && g < r - 60 && b < r - 60 && std::abs(g - b) < 30) ++reddish;
  }
  CHECK(colours.size() > 20);
  CHECK(blue > 64 * 64 / 2);   // the floor fills most of the frame
  CHECK(orange > 5);           // arm and walls
  CHECK(reddish > 5);          // the 5 cm target
  // Stepping changes the picture where the arm moves.
  const float a[2] = {1, 1};
  std::vector<uint8_t> before = obs;
  for (int i = 0; i < 10; ++i) env->step(a, 2, obs.data(), obs.size());
  CHECK(obs != before);
}

TEST_CASE("env errors: bad actions and buffers change nothing") {
  auto env = make_env("reacher_easy", 9);
  std::vector<uint8_t> obs(env->observation_size());
  const float ok[2] = {0.5f, 0.5f};
  auto status_of = [](auto&& f) {
    try {
      f();
    } catch (const dn::Error& e) {
      return e.status();
    }
    return DN_OK;
  };
  CHECK(status_of([&] { env->step(ok, 2, nullptr, 0); }) == DN_ESTATE);
  CHECK(status_of([&] { env->state(nullptr, 8); }) == DN_EINVAL);
  double s[8];
  CHECK(status_of([&] { env->state(s, 8); }) == DN_ESTATE);
  CHECK(status_of([&] { env->reset(obs.data(), obs.size() - 1); }) == DN_EBUFSIZE);
  env->reset(obs.data(), obs.size());
  double before[8], after[8];
  env->state(before, 8);
  const float nan_action[2] = {0.1f, NAN};
  const float inf_action[2] = {INFINITY, 0.0f};
  CHECK(status_of([&] { env->step(nan_action, 2, obs.data(), obs.size()); }) == DN_EINVAL);
  CHECK(status_of([&] { env->step(inf_action, 2, obs.data(), obs.size()); }) == DN_EINVAL);
  CHECK(status_of([&] { env->step(ok, 3, obs.data(), obs.size()); }) == DN_EINVAL);
  CHECK(status_of([&] { env->step(ok, 2, obs.data(), 10); }) == DN_EBUFSIZE);
  CHECK(status_of([&] { env->state(s, 7); }) == DN_EBUFSIZE);
  env->state(after, 8);
  CHECK(std::memcmp(before, after, sizeof before) == 0);
  // Out-of-range actions are clipped: 5 behaves exactly as 1.
  auto e1 = make_env("reacher_easy", 9), e2 = make_env("reacher_easy", 9);
  e1->reset(nullptr, 0);
  e2->reset(nullptr, 0);
  const float big[2] = {5.0f, -7.0f}, unit[2] = {1.0f, -1.0f};
  for (int i = 0; i < 20; ++i) {
    e1->step(big, 2, nullptr, 0);
    e2->step(unit, 2, nullptr, 0);
  }
  e1->state(before, 8);
  e2->state(after, 8);
  CHECK(std::memcmp(before, after, sizeof before) == 0);
}

TEST_CASE("registry: unknown ids name the valid ones") {
  try {
    make_env("reacher_hard", 0);
    FAIL("expected DN_ENOTFOUND");
  } catch (const dn::Error& e) {
    CHECK(e.status() == DN_ENOTFOUND);
    CHECK(std::string(e.what()).find("reacher_easy_noiseless") != std::string::npos);
  }
  CHECK(registered_envs().size() >= 2);
}

TEST_CASE("reacher fidelity: mean random-action return over seeds 0..29 lies in the MuJoCo band") {
  // envs_reference.md: MuJoCo mean 56 (std 100) for uniform random actions; band for a 30-seed mean: 15..150.
  double total = 0;
  for (uint64_t seed = 0; seed < 30; ++seed) {
    auto env = make_env("reacher_easy", seed);
    dn::Rng actions(seed);
    env->reset(nullptr, 0);
    StepOutcome r;
    do {
      const float a[2] = {static_cast<float>(actions.uniform(-1, 1)), static_cast<float>(actions.uniform(-1, 1))};
      r = env->step(a, 2, nullptr, 0);
      total += r.reward;
    } while (!r.truncated);
  }
  const double mean = total / 30;
  MESSAGE("reacher_easy random-action mean return over 30 seeds: " << mean);
  CHECK(mean >= 15);
  CHECK(mean <= 150);
}

TEST_CASE("ODE failures throw dn::Error instead of aborting the process") {
  ensure_ode_ready();
  // ODE's argument checks call its debug handler, which by default aborts; ours throws.
  CHECK_THROWS_AS(dBodyCreate(nullptr), dn::Error);
}
