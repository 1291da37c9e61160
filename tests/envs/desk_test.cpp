// The desk (RoboDesk with a TV, desk_tv_green_hue_*): Panda kinematics against MuJoCo's compiled model,
// the IK action scale, joint ranges and the state layout, a scripted IK policy that presses the green
// button (light, TV hue and reward respond), noise state dimensions, and reproducibility per seed.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/rng.h"
#include "envs/desk/desk_task.h"
#include "envs/registry.h"

using namespace dn::envs;
using namespace dn::envs::desk;

namespace {

double dist(const Vec3& a, const Vec3& b) { return std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]); }

// Scripted IK policy: the end-effector to (button x, y) at 0.95 m, then straight down.
void press_policy(const Vec3& ee, double* a) {
  const Vec3& b = DeskPhysics::kGreenButton;
  const double dx = b[0] - ee[0], dy = b[1] - ee[1];
  a[0] = std::clamp(100 * dx, -1.0, 1.0);
  a[1] = std::clamp(100 * dy, -1.0, 1.0);
  a[2] = std::hypot(dx, dy) < 0.01 ? -1.0 : std::clamp(100 * (0.95 - ee[2]), -1.0, 1.0);
  a[3] = 0;
  a[4] = -1;
}

DeskNoiseConfig noise_config(bool enabled) {
  DeskNoiseConfig c;
  c.enabled = enabled;
  return c;
}

struct Trace {
  std::vector<uint8_t> frames;
  std::vector<double> rewards, states, noise;
};

Trace run_env(Environment& env, uint64_t action_seed, int steps, bool pixels) {
  const EnvInfo info = env.info();
  std::vector<uint8_t> obs(env.observation_size());
  std::vector<double> s(info.state_dim), n(info.noise_state_dim);
  Trace t;
  env.reset(pixels ? obs.data() : nullptr, pixels ? obs.size() : 0);
  if (pixels) t.frames.insert(t.frames.end(), obs.begin(), obs.end());
  dn::Rng rng(action_seed);
  std::vector<float> a(info.action_dim);
  for (int i = 0; i < steps; ++i) {
    for (auto& x : a) x = static_cast<float>(rng.uniform(-1, 1));
    t.rewards.push_back(env.step(a.data(), a.size(), pixels ? obs.data() : nullptr, pixels ? obs.size() : 0).reward);
    if (pixels) t.frames.insert(t.frames.end(), obs.begin(), obs.end());
    env.state(s.data(), s.size());
    t.states.insert(t.states.end(), s.begin(), s.end());
    env.noise_state(n.data(), n.size());
    t.noise.insert(t.noise.end(), n.begin(), n.end());
  }
  return t;
}

bool same_doubles(const std::vector<double>& x, const std::vector<double>& y) {
  return x.size() == y.size() && (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(double)) == 0);
}

// Mean of channel c over rows [r0, r1) of a 96x96 RGB frame.
double mean_channel(const uint8_t* rgb, int r0, int r1, int c) {
  double s = 0;
  for (int y = r0; y < r1; ++y)
    for (int x = 0; x < 96; ++x) s += rgb[(y * 96 + x) * 3 + c];
  return s / ((r1 - r0) * 96.0);
}

}  // namespace

TEST_CASE("desk arm: forward kinematics of the end-effector site equals MuJoCo's compiled model") {
  const double zero[Panda::kJoints] = {};
  const Vec3 e0 = Panda::end_effector(zero);
  CHECK(std::abs(e0[0] - 0.00026) < 1e-5);
  CHECK(std::abs(e0[1] - 0.31007) < 1e-5);
  CHECK(std::abs(e0[2] - 1.67083) < 1e-5);
  const Vec3 e1 = Panda::end_effector(Panda::kInitPose.data());
  CHECK(std::abs(e1[0] - 0.01732) < 1e-5);
  CHECK(std::abs(e1[1] - 0.65303) < 1e-5);
  CHECK(std::abs(e1[2] - 1.11305) < 1e-5);

  // The simulated arm agrees with the kinematics after placement.
  DeskPhysics p;
  p.set_robot(Panda::kInitPose.data());
  CHECK(dist(p.end_effector(), e1) < 1e-9);
  for (int i = 0; i < Panda::kJoints; ++i) CHECK(p.arm().qpos()[i] == doctest::Approx(Panda::kInitPose[i]));
}

TEST_CASE("desk arm: the Jacobian matches finite differences and the IK reaches nearby targets") {
  const auto& q0 = Panda::kInitPose;
  double jac[18];
  Panda::jacobian(q0.data(), jac);
  for (int k = 0; k < Panda::kIkJoints; ++k) {
    auto qp = q0, qm = q0;
    qp[k] += 1e-6;
    qm[k] -= 1e-6;
    const Vec3 ep = Panda::end_effector(qp.data()), em = Panda::end_effector(qm.data());
    for (int i = 0; i < 3; ++i) CHECK(jac[i * 6 + k] == doctest::Approx((ep[i] - em[i]) / 2e-6).epsilon(1e-5));
  }
  for (const Vec3 offset : {Vec3{0.01, 0, 0}, Vec3{0, -0.01, 0}, Vec3{0.05, 0.05, -0.1}, Vec3{-0.2, 0, -0.25}}) {
    auto q = q0;
    const Vec3 e = Panda::end_effector(q.data());
    const Vec3 target{e[0] + offset[0], e[1] + offset[1], e[2] + offset[2]};
    CHECK(Panda::solve_ik(q.data(), target) < 1e-6);
    CHECK(dist(Panda::end_effector(q.data()), target) < 1e-6);
    CHECK(q[6] == q0[6]);  // joint 7 is not an IK joint
  }
}

TEST_CASE("desk arm: action[0:3] moves the IK target 1 cm per unit; in free space the site follows along the axis") {
  // Measured: 50 control steps at |a| = 1 move the site 7.9-8.0 cm along the axis (1.6 mm per step, the
  // spec's calibration for MuJoCo's heavily damped servos), < 1 mm across.
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {1.0, -1.0}) {
      CAPTURE(axis);
      CAPTURE(sign);
      DeskPhysics p;
      p.set_robot(Panda::kInitPose.data());
      double a[5] = {0, 0, 0, 0, 0};
      a[axis] = sign;
      // The IK target is exactly 1 cm away along the axis.
      const auto ctrl = Panda::targets_from_action(p.arm().qpos().data(), p.end_effector(), a);
      const Vec3 t = Panda::end_effector(ctrl.data()), e = p.end_effector();
      for (int i = 0; i < 3; ++i) CHECK(std::abs(t[i] - e[i] - (i == axis ? 0.01 * sign : 0.0)) < 1e-9);
      const Vec3 start = p.end_effector();
      for (int k = 0; k < 50; ++k) p.control_step(a);
      const Vec3 end = p.end_effector();
      for (int i = 0; i < 3; ++i) {
        const double d = end[i] - start[i];
        if (i == axis) {
          CHECK(d * sign > 0.070);
          CHECK(d * sign < 0.090);
        } else {
          CHECK(std::abs(d) < 0.003);
        }
      }
    }
  }
}

TEST_CASE("desk arm: wrist and gripper actions") {
  DeskPhysics p;
  p.set_robot(Panda::kInitPose.data());
  const double q6 = p.arm().qpos()[6];
  const double a[5] = {0, 0, 0, 1, 1};
  const auto ctrl = Panda::targets_from_action(p.arm().qpos().data(), p.end_effector(), a);
  CHECK(ctrl[6] == doctest::Approx(q6 + 0.02 * 2.9671));
  CHECK(ctrl[7] == doctest::Approx(0.04));
  CHECK(ctrl[8] == doctest::Approx(0.04));
  for (int k = 0; k < 100; ++k) p.control_step(a);
  CHECK(p.arm().qpos()[6] > q6 + 1.0);   // ~0.06 rad per step, held back by the servo's lag
  CHECK(p.arm().qpos()[7] > 0.039);      // gripper open
  CHECK(p.arm().qpos()[8] > 0.039);
  const double close[5] = {0, 0, 0, 0, -1};
  for (int k = 0; k < 100; ++k) p.control_step(close);
  CHECK(p.arm().qpos()[7] < 0.001);
  CHECK(p.arm().qpos()[8] < 0.001);
}

TEST_CASE("desk: state layout, 9 joint positions within their ranges under random actions") {
  auto env = make_env("desk_tv_green_hue_noiseless", 21);
  const EnvInfo info = env->info();
  REQUIRE(info.state_dim == DeskTvGreenHue::kStateDim);
  CHECK(info.action_dim == 5);
  CHECK(info.obs_width == 96);
  CHECK(info.obs_height == 96);
  CHECK(info.max_episode_steps == 500);
  CHECK(info.action_repeat == 2);
  CHECK(info.physics_timestep == doctest::Approx(0.002));
  CHECK(info.control_timestep == doctest::Approx(0.02));
  auto& task = dynamic_cast<DeskTvGreenHue&>(env->task());
  std::vector<double> s(info.state_dim);
  env->reset(nullptr, 0);
  env->state(s.data(), s.size());
  for (int j = 0; j < 9; ++j) {
    // Reset: mean pose + 0.15 U(ctrlrange), clipped to the joint range.
    CHECK(s[j] >= std::max(Panda::kInitPose[j] + 0.15 * Panda::kCtrlLow[j], Panda::kJointLow[j]) - 1e-12);
    CHECK(s[j] <= std::min(Panda::kInitPose[j] + 0.15 * Panda::kCtrlHigh[j], Panda::kJointHigh[j]) + 1e-12);
    CHECK(s[9 + j] == 0);
  }
  dn::Rng rng(5);
  bool in_range = true, consistent = true, moved = false;
  const std::vector<double> s0 = s;
  for (int i = 0; i < 300; ++i) {
    float a[5];
    for (auto& x : a) x = static_cast<float>(rng.uniform(-1, 1));
    env->step(a, 5, nullptr, 0);
    env->state(s.data(), s.size());
    for (int j = 0; j < 9; ++j)
      in_range = in_range && s[j] >= Panda::kJointLow[j] - 2e-3 && s[j] <= Panda::kJointHigh[j] + 2e-3;
    const auto& q = task.physics().arm().qpos();
    const auto v = task.physics().arm().qvel();
    for (int j = 0; j < 9; ++j) consistent = consistent && s[j] == q[j] && s[9 + j] == v[j];
    for (int o = 0; o < DeskPhysics::kObjects; ++o) {
      const Frame f = task.physics().object_frame(o);
      for (int k = 0; k < 3; ++k) consistent = consistent && s[18 + 3 * o + k] == f.pos[k];
    }
    for (int c = 0; c < 3; ++c) {
      consistent = consistent && s[27 + c] == task.physics().button_q(c) && s[30 + c] == s[27 + c];
      in_range = in_range && s[27 + c] <= 1e-4 && s[27 + c] >= -0.0055;
    }
    const Vec3 ee = task.physics().end_effector();
    consistent = consistent && s[33] == ee[0] && s[34] == ee[1] && s[35] == ee[2];
    // The FK of the joint state is the simulated site.
    consistent = consistent && dist(Panda::end_effector(s.data()), ee) < 1e-4;
    for (int j = 0; j < 9; ++j) moved = moved || std::abs(s[j] - s0[j]) > 0.05;
  }
  CHECK(in_range);
  CHECK(consistent);
  CHECK(moved);
}

TEST_CASE("desk: a scripted IK policy presses the green button; light, TV and reward respond (noiseless)") {
  DeskTvGreenHue task(noise_config(false), dn::Rng(1));
  dn::Rng init(3);
  task.initialize_episode(init);
  CHECK(task.tv_reward() == 0.0);  // a black screen with the button up
  std::vector<double> rewards, tv;
  int pressed_at = -1;
  for (int t = 0; t < 400 && pressed_at < 0; ++t) {
    double a[5];
    press_policy(task.physics().end_effector(), a);
    task.control_step(a);
    rewards.push_back(task.reward(0));
    tv.push_back(task.tv_reward());
    const double q = task.physics().light_q(kGreen);
    // The reward is exactly the clipped sum of its terms, and the TV follows the hue formula:
    // the screen is black, so every pixel's green is round(255 w), w = clip(0.75 (-q / 0.005), 0, 1).
    const double w = std::clamp(0.75 * (-q / 0.005), 0.0, 1.0);
    REQUIRE(task.tv_reward() == doctest::Approx(std::nearbyint(255 * w) / 255).epsilon(1e-12));
    const bool pressed = q < -0.00453;
    CHECK(task.physics().pressed(kGreen) == pressed);
    REQUIRE(task.reward(0) ==
            doctest::Approx(std::clamp(0.5 * task.tv_reward() + 0.25 * task.distance_reward() + 0.25 * pressed, 0.0, 1.0)));
    if (pressed) pressed_at = t;
  }
  REQUIRE(pressed_at > 20);
  // 20 steps (3 cm) before the press the button was still up and the TV black; the TV turns green as
  // the button goes down (the hue follows the joint continuously).
  const double reward_before = rewards[pressed_at - 20];
  CHECK(tv[pressed_at - 20] == 0.0);
  CHECK(tv[pressed_at] > 0.74);
  MESSAGE("green button pressed after " << pressed_at + 1 << " control steps; site z " << task.physics().end_effector()[2]);
  CHECK(pressed_at < 300);  // measured: 155 steps from this start (MuJoCo's RoboDesk: ~172)
  // Hold it down: the light stays on, the TV stays green, the reward stays high.
  for (int t = 0; t < 50; ++t) {
    double a[5];
    press_policy(task.physics().end_effector(), a);
    task.control_step(a);
  }
  CHECK(task.physics().light_q(kGreen) < -0.00453);
  CHECK(task.tv_reward() > 0.74);  // w = 0.75 at full travel: round(191.25) / 255 = 0.749
  CHECK(task.reward(0) > reward_before + 0.25 + 0.3);
  CHECK(task.distance_reward() > 0.9);
  // The other buttons were not pressed.
  CHECK(task.physics().button_q(kRed) > -0.001);
  CHECK(task.physics().button_q(kBlue) > -0.001);

  // Releasing (moving up) lets the spring return the button within 0.2 s.
  for (int t = 0; t < 30; ++t) {
    const double up[5] = {0, 0, 1, 0, -1};
    task.control_step(up);
  }
  CHECK(task.physics().light_q(kGreen) > -0.0005);
  CHECK(task.tv_reward() < 0.1);
}

TEST_CASE("desk: pressing on the noisy id turns the noisy reading and the TV green, and shows in the pixels") {
  for (const char* id : {"desk_tv_green_hue_noisy", "desk_tv_green_hue_noiseless"}) {
    CAPTURE(id);
    auto env = make_env(id, 8);
    auto& task = dynamic_cast<DeskTvGreenHue&>(env->task());
    std::vector<uint8_t> obs(env->observation_size()), before, after;
    env->reset(obs.data(), obs.size());
    before = obs;
    double tv_before = task.tv_reward(), reading_before = task.noise().button_reading(), reward_before = 0;
    int steps = 0;
    double reward_after = 0;
    for (; steps < 200 && !task.physics().pressed(kGreen); ++steps) {
      double a[5];
      press_policy(task.physics().end_effector(), a);
      const float af[5] = {float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4])};
      reward_before = reward_after;
      reward_after = env->step(af, 5, nullptr, 0).reward;
    }
    REQUIRE(task.physics().pressed(kGreen));
    for (int t = 0; t < 20; ++t) {
      double a[5];
      press_policy(task.physics().end_effector(), a);
      const float af[5] = {float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4])};
      reward_after = env->step(af, 5, t == 19 ? obs.data() : nullptr, t == 19 ? obs.size() : 0).reward;
    }
    after = obs;
    CHECK(task.physics().pressed(kGreen));
    CHECK(task.noise().button_reading() > reading_before + 0.5);
    CHECK(task.tv_reward() > tv_before + 0.2);
    CHECK(reward_after > reward_before + 0.5);  // two control steps: +0.25 pressed and the TV term each
    // The TV (the top half of the frame) turns green in the observation.
    const double g_before = mean_channel(before.data(), 0, 40, 1), g_after = mean_channel(after.data(), 0, 40, 1);
    MESSAGE(std::string(id) << ": TV rows mean green " << g_before << " -> " << g_after);
    CHECK(g_after > g_before + 40);
  }
}

TEST_CASE("desk: noise state dimensions, same seed same bytes, saved random state replays") {
  auto quiet = make_env("desk_tv_green_hue_noiseless", 1);
  CHECK(quiet->info().noise_state_dim == 0);
  auto noisy = make_env("desk_tv_green_hue_noisy", 1);
  CHECK(noisy->info().noise_state_dim > 0);
  CHECK(noisy->info().noise_state_dim == static_cast<int>(noisy->noise_state_names().size()));

  for (const char* id : {"desk_tv_green_hue_noisy", "desk_tv_green_hue_noiseless"}) {
    CAPTURE(id);
    auto a = make_env(id, 42), b = make_env(id, 42), c = make_env(id, 43);
    const Trace ta = run_env(*a, 7, 10, true), tb = run_env(*b, 7, 10, true), tc = run_env(*c, 7, 10, true);
    CHECK(ta.frames == tb.frames);
    CHECK(same_doubles(ta.rewards, tb.rewards));
    CHECK(same_doubles(ta.states, tb.states));
    CHECK(same_doubles(ta.noise, tb.noise));
    CHECK(ta.frames != tc.frames);
    CHECK_FALSE(same_doubles(ta.states, tc.states));
  }

  // The random state saved between episodes, loaded into an env of the same id and seed that has run
  // an episode since, replays the same next episode (task-owned noise included).
  auto e1 = make_env("desk_tv_green_hue_noisy", 9), e2 = make_env("desk_tv_green_hue_noisy", 9);
  const auto saved = e1->save_random_state();
  const Trace first = run_env(*e1, 3, 5, false);
  run_env(*e2, 4, 500, false);  // a full episode: every stream moves on
  CHECK_FALSE(e2->episode_running());
  const Trace drifted = run_env(*e2, 3, 5, false);
  CHECK_FALSE(same_doubles(drifted.noise, first.noise));
  run_env(*e2, 4, 500, false);
  e2->load_random_state(saved);
  const Trace replay = run_env(*e2, 3, 5, false);
  CHECK(same_doubles(replay.states, first.states));
  CHECK(same_doubles(replay.noise, first.noise));
  CHECK(same_doubles(replay.rewards, first.rewards));
}
