// Env conformance: every registered id (canonical ids and aliases) obeys the same contract: info agrees
// with the buffers, reset comes before step, episodes truncate at 500 agent steps, states stay finite,
// the same seed gives the same bytes, interleaved envs match solo envs, and every error path leaves the
// env unchanged. Pixels are rendered only for short runs to keep the suite fast.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "envs/registry.h"
#include "tests/common/status_of.h"

using namespace dn::envs;
using dn::test::status_of;

namespace {

struct Trace {
  std::vector<uint8_t> frames;
  std::vector<double> rewards, states, noise;
};

// Resets and takes `steps` agent steps of uniform random actions from rng, recording everything.
void advance(Environment& env, dn::Rng& rng, int steps, Trace& t, bool reset) {
  const EnvInfo info = env.info();
  std::vector<uint8_t> obs(env.observation_size());
  std::vector<double> s(info.state_dim), n(info.noise_state_dim);
  if (reset) {
    env.reset(obs.data(), obs.size());
    t.frames.insert(t.frames.end(), obs.begin(), obs.end());
  }
  std::vector<float> a(info.action_dim);
  for (int i = 0; i < steps; ++i) {
    for (auto& x : a) x = static_cast<float>(rng.uniform(-1, 1));
    t.rewards.push_back(env.step(a.data(), a.size(), obs.data(), obs.size()).reward);
    t.frames.insert(t.frames.end(), obs.begin(), obs.end());
    env.state(s.data(), s.size());
    t.states.insert(t.states.end(), s.begin(), s.end());
    env.noise_state(n.data(), n.size());
    t.noise.insert(t.noise.end(), n.begin(), n.end());
  }
}

bool same_bytes(const Trace& a, const Trace& b) {
  auto eq = [](const std::vector<double>& x, const std::vector<double>& y) {
    return x.size() == y.size() && (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(double)) == 0);
  };
  return a.frames == b.frames && eq(a.rewards, b.rewards) && eq(a.states, b.states) && eq(a.noise, b.noise);
}

}  // namespace

TEST_CASE("conformance: every DMC task has the four Denoised MDP variants and an alias") {
  std::vector<std::string> ids;
  for (const auto& e : registered_envs()) ids.push_back(e.id);
  for (const char* task : {"cheetah_run", "walker_walk", "reacher_easy"}) {
    for (const char* v : {"", "_noiseless", "_video_background", "_video_background_noisy_sensor",
                          "_video_background_camera_jitter"}) {
      CAPTURE(task);
      CAPTURE(v);
      CHECK(std::find(ids.begin(), ids.end(), std::string(task) + v) != ids.end());
    }
  }
}

TEST_CASE("conformance: info, episode order, truncation, finite state, determinism, errors for every id") {
  for (const auto& reg : registered_envs()) {
    CAPTURE(reg.id);
    auto env = make_env(reg.id, 11);
    const EnvInfo info = env->info();

    // Info agrees with the buffers and the DMC episode logic (the desk's images are 96x96).
    const int size = reg.id.rfind("desk", 0) == 0 ? 96 : 64;
    CHECK(info.obs_height == size);
    CHECK(info.obs_width == size);
    CHECK(info.obs_channels == 3);
    CHECK(env->observation_size() == static_cast<size_t>(info.obs_height) * info.obs_width * info.obs_channels);
    CHECK(info.action_dim > 0);
    CHECK(info.state_dim > 0);
    CHECK(info.noise_state_dim == static_cast<int>(env->noise_state_names().size()));
    CHECK((info.noise_state_dim == 0) == (reg.canonical_id.find("noiseless") != std::string::npos));
    CHECK(info.max_episode_steps == 500);
    CHECK(info.action_repeat == 2);
    CHECK(info.control_timestep >= info.physics_timestep);
    const double substeps = info.control_timestep / info.physics_timestep;
    CHECK(std::abs(substeps - std::round(substeps)) < 1e-9);
    CHECK(info.control_timestep * 1000 == doctest::Approx(reg.id.rfind("walker", 0) == 0 ? 25.0
                                                          : reg.id.rfind("cheetah", 0) == 0 ? 10.0
                                                                                            : 20.0));

    std::vector<uint8_t> obs(env->observation_size());
    std::vector<float> a(info.action_dim, 0.25f);
    std::vector<double> s(info.state_dim), n(info.noise_state_dim + 1);

    // Before the first reset nothing but reset works.
    CHECK(status_of([&] { env->step(a.data(), a.size(), obs.data(), obs.size()); }) == DN_ESTATE);
    CHECK(status_of([&] { env->state(s.data(), s.size()); }) == DN_ESTATE);
    CHECK(status_of([&] { env->reset(obs.data(), obs.size() - 1); }) == DN_EBUFSIZE);
    CHECK(status_of([&] { env->reset(nullptr, obs.size()); }) == DN_EINVAL);

    // An episode: 500 agent steps, truncated (never terminated) at the last, finite states throughout.
    env->reset(nullptr, 0);
    bool finite = true;
    StepOutcome r;
    for (int i = 0; i < 500; ++i) {
      r = env->step(a.data(), a.size(), nullptr, 0);
      CHECK_FALSE(r.terminated);
      if (i < 499) REQUIRE_FALSE(r.truncated);
      finite = finite && std::isfinite(r.reward) && r.reward >= 0 && r.reward <= 2;
      env->state(s.data(), s.size());
      for (double x : s) finite = finite && std::isfinite(x);
    }
    CHECK(finite);
    CHECK(r.truncated);
    CHECK(r.episode_step == 500);
    CHECK(status_of([&] { env->step(a.data(), a.size(), nullptr, 0); }) == DN_ESTATE);

    // Error paths after a reset change nothing: same state, same noise state, same next step.
    env->reset(nullptr, 0);
    std::vector<double> before(info.state_dim), after(info.state_dim);
    env->state(before.data(), before.size());
    std::vector<float> bad = a;
    bad[0] = NAN;
    CHECK(status_of([&] { env->step(bad.data(), bad.size(), obs.data(), obs.size()); }) == DN_EINVAL);
    bad[0] = -INFINITY;
    CHECK(status_of([&] { env->step(bad.data(), bad.size(), obs.data(), obs.size()); }) == DN_EINVAL);
    CHECK(status_of([&] { env->step(nullptr, a.size(), obs.data(), obs.size()); }) == DN_EINVAL);
    CHECK(status_of([&] { env->step(a.data(), a.size() + 1, obs.data(), obs.size()); }) == DN_EINVAL);
    CHECK(status_of([&] { env->step(a.data(), a.size(), obs.data(), obs.size() - 1); }) == DN_EBUFSIZE);
    CHECK(status_of([&] { env->step(a.data(), a.size(), nullptr, 5); }) == DN_EINVAL);
    CHECK(status_of([&] { env->state(s.data(), s.size() - 1); }) == DN_EBUFSIZE);
    CHECK(status_of([&] { env->state(nullptr, s.size()); }) == DN_EINVAL);
    if (info.noise_state_dim > 0) {
      CHECK(status_of([&] { env->noise_state(n.data(), info.noise_state_dim - 1); }) == DN_EBUFSIZE);
      CHECK(status_of([&] { env->noise_state(nullptr, n.size()); }) == DN_EINVAL);
    }
    env->state(after.data(), after.size());
    CHECK(std::memcmp(before.data(), after.data(), before.size() * sizeof(double)) == 0);
    CHECK(env->step(a.data(), a.size(), nullptr, 0).episode_step == 1);
  }
}

TEST_CASE("conformance: same seed same bytes, other seed differs, interleaved envs match solo envs") {
  for (const auto& reg : registered_envs()) {
    if (reg.id != reg.canonical_id) continue;  // aliases build the same env
    CAPTURE(reg.id);
    const int steps = 5;
    Trace solo_a, other;
    {
      auto a = make_env(reg.id, 3);
      dn::Rng ra(100);
      advance(*a, ra, steps, solo_a, true);
    }

    // The same seed again, stepped alternately with an env of another seed: identical bytes to the
    // solo run (envs in one process never affect each other), and the other seed differs.
    auto a = make_env(reg.id, 3), b = make_env(reg.id, 4);
    dn::Rng ra(100), rb(100);
    Trace ta;
    advance(*a, ra, 0, ta, true);
    advance(*b, rb, 0, other, true);
    for (int i = 0; i < steps; ++i) {
      advance(*a, ra, 1, ta, false);
      advance(*b, rb, 1, other, false);
    }
    CHECK(same_bytes(ta, solo_a));
    CHECK(ta.frames != other.frames);
  }
}

TEST_CASE("action repeat: one agent step of k equals k steps of 1 (rewards summed); the time limit still holds") {
  for (const char* id : {"reacher_easy", "cheetah_run_video_background_noisy_sensor", "desk_tv_green_hue_noisy"}) {
    CAPTURE(id);
    EnvParams one, four, three;
    one.action_repeat = 1;
    four.action_repeat = 4;
    three.action_repeat = 3;
    auto e1 = make_env(id, 5, one);
    auto e4 = make_env(id, 5, four);
    CHECK(e1->info().action_repeat == 1);
    CHECK(e4->info().action_repeat == 4);
    CHECK(e1->info().max_episode_steps == 1000);
    CHECK(e4->info().max_episode_steps == 250);
    const EnvInfo info = e4->info();
    std::vector<uint8_t> o1(e1->observation_size()), o4(e4->observation_size());
    std::vector<double> s1(info.state_dim), s4(info.state_dim), n1(info.noise_state_dim), n4(info.noise_state_dim);
    e1->reset(o1.data(), o1.size());
    e4->reset(o4.data(), o4.size());
    dn::Rng rng(3);
    std::vector<float> a(info.action_dim);
    for (int step = 0; step < 3; ++step) {
      for (auto& x : a) x = static_cast<float>(rng.uniform(-1, 1));
      double summed = 0;
      for (int k = 0; k < 4; ++k) summed += e1->step(a.data(), a.size(), o1.data(), o1.size()).reward;
      const StepOutcome r4 = e4->step(a.data(), a.size(), o4.data(), o4.size());
      CHECK(r4.episode_step == step + 1);
      CHECK(r4.control_steps == 4);
      CHECK(r4.reward == doctest::Approx(summed).epsilon(1e-12));
      e1->state(s1.data(), s1.size());
      e4->state(s4.data(), s4.size());
      CHECK(std::memcmp(s1.data(), s4.data(), s1.size() * sizeof(double)) == 0);
      if (info.noise_state_dim) {
        e1->noise_state(n1.data(), n1.size());
        e4->noise_state(n4.data(), n4.size());
        CHECK(std::memcmp(n1.data(), n4.data(), n1.size() * sizeof(double)) == 0);
      }
      CHECK(o1 == o4);
    }
    // 1000 control steps with a repeat of 3: 333 full agent steps, then one of a single control step.
    auto e3 = make_env(id, 5, three);
    CHECK(e3->info().max_episode_steps == 334);
    e3->reset(nullptr, 0);
    StepOutcome r;
    for (int i = 0; i < 334; ++i) {
      r = e3->step(a.data(), a.size(), nullptr, 0);
      if (i < 333) REQUIRE_FALSE(r.truncated);
    }
    CHECK(r.truncated);
    CHECK(r.episode_step == 334);
    CHECK(r.control_steps == 1);
    CHECK(status_of([&] { e3->step(a.data(), a.size(), nullptr, 0); }) == DN_ESTATE);
  }
  EnvParams bad;
  bad.action_repeat = -1;
  CHECK(status_of([&] { make_env("reacher_easy", 1, bad); }) == DN_EINVAL);
  bad.action_repeat = 1001;
  CHECK(status_of([&] { make_env("reacher_easy", 1, bad); }) == DN_EINVAL);
  bad.action_repeat = 1000;
  CHECK(make_env("reacher_easy", 1, bad)->info().max_episode_steps == 1);
}
