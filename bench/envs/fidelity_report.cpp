// Fidelity report for cheetah_run and walker_walk: our ODE port against MuJoCo 2.2.2 running DeepMind's
// own models. Two MuJoCo references per figure:
//  * "DMC ref": envs_reference.md, DMC's numpy seeds 0..29 (other initial states, other actions);
//  * "MuJoCo same states": MuJoCo 2.2.2 (Debian libmujoco 2.2.2) with DeepMind's cheetah.xml / walker.xml,
//    started from exactly the initial states of our seeds 0..29 (Rng(derive_seed(seed, InitialState)) as
//    initialize_episode draws them) and driven by our action streams (Rng(1000 + seed), one draw per
//    agent step, cast to float), with dm_control's step logic.
// The gap to "MuJoCo same states" measures the port; the gap to "DMC ref" adds the sampling spread of a
// 30-seed mean. tests/envs checks the bands and the same-state figures; the one check that fails
// against the DMC reference (walker zero-action torso height after 1 s, 15% tolerance) is only here.
#include <cmath>
#include <cstdio>
#include <memory>

#include "core/rng.h"
#include "envs/cheetah/cheetah.h"
#include "envs/environment.h"
#include "envs/walker/walker.h"

using namespace dn::envs;

namespace {

struct Figures {
  double ret = 0, h1 = 0, h5 = 0, speed = 0;
};

// Mean over seeds 0..29 of one policy (0 zero, 1 uniform random per agent step), 500 agent steps.
Figures run(bool walker, int policy) {
  Figures f;
  for (uint64_t seed = 0; seed < 30; ++seed) {
    std::unique_ptr<Task> task;
    if (walker) task = std::make_unique<WalkerWalk>();
    else task = std::make_unique<CheetahRun>();
    Environment env(std::move(task), EnvConfig{}, seed);
    env.reset(nullptr, 0);
    dn::Rng actions(1000 + seed);
    double speed = 0;
    for (int i = 0; i < 500; ++i) {
      float a[6] = {};
      if (policy == 1)
        for (auto& x : a) x = static_cast<float>(actions.uniform(-1, 1));
      f.ret += env.step(a, 6, nullptr, 0).reward / 30;
      if (walker) {
        const auto& p = dynamic_cast<WalkerWalk&>(env.task()).physics();
        if (i + 1 == 20) f.h1 += p.torso_height() / 30;
        if (i + 1 == 100) f.h5 += p.torso_height() / 30;
      } else {
        speed += dynamic_cast<CheetahRun&>(env.task()).physics().speed() / 500;  // per agent step
      }
    }
    f.speed += speed / 30;
  }
  return f;
}

int failures = 0;

void row(const char* name, double ours, double same_states, double dmc_ref, double tolerance) {
  const double gap = ours / dmc_ref - 1;
  const bool ok = tolerance <= 0 || std::abs(gap) <= tolerance;
  if (!ok) ++failures;
  std::printf("%-44s ours %9.4f | MuJoCo same states %9.4f (%+6.1f%%) | DMC ref %9.4f (%+6.1f%%)", name, ours,
              same_states, 100 * (ours / same_states - 1), dmc_ref, 100 * gap);
  if (tolerance > 0) std::printf("  tol %2.0f%%: %s", 100 * tolerance, ok ? "within" : "OUTSIDE TOLERANCE");
  std::printf("\n");
}

}  // namespace

int main() {
  const Figures wz = run(true, 0), wr = run(true, 1), cz = run(false, 0), cr = run(false, 1);
  std::printf("Mean over seeds 0..29 (30 episodes of 500 agent steps, action repeat 2)\n");
  row("walker_walk zero: torso height after 1 s (m)", wz.h1, 0.2625, 0.225, 0.15);
  row("walker_walk zero: torso height after 5 s (m)", wz.h5, 0.1795, 0.164, 0.15);
  row("walker_walk zero: return", wz.ret, 18.974, 21.7, 0);
  row("walker_walk random: return", wr.ret, 42.022, 40.0, 0);
  row("cheetah_run zero: return", cz.ret, 0.120, 0.13, 0);
  row("cheetah_run random: return", cr.ret, 7.248, 6.08, 0);
  // Ours is sampled after each agent step (every second control step), MuJoCo's after every control step.
  row("cheetah_run random: mean forward speed (m/s)", cr.speed, -0.1533, -0.19, 0);
  std::printf("Return bands (envs_reference.md) for the returns: walker random 30..52, zero 10..40; cheetah random 3..12,"
              " zero 0..1 (checked in tests/envs).\n");
  std::printf("%d figure(s) outside the issue's tolerance against the DMC reference.\n", failures);
  return 0;
}
