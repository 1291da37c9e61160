// Checks shared by the cheetah and walker tests: a random-action stability sweep and a colour census of a
// rendered frame. Same code for both tasks, so their figures are comparable.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/rng.h"

namespace dn::envs::testing {

struct StabilityStats {
  double worst_limit = 0, worst_penetration = 0, worst_drift = 0;
  bool finite = true;
};

// `seeds` episodes of 1000 control steps, a fresh uniform action every 2 steps (the action repeat).
// Penetration is counted from control step `penetration_from` (a falling walker lands hard first).
template <class Task, class Physics, int StateDim>
StabilityStats random_action_stability(int seeds, int penetration_from) {
  StabilityStats r;
  for (uint64_t seed = 0; seed < static_cast<uint64_t>(seeds); ++seed) {
    Task task;
    Rng rng(seed), actions(seed + 77);
    task.initialize_episode(rng);
    const auto& m = task.physics().model();
    double a[Physics::kNumJoints];
    for (int step = 0; step < 1000; ++step) {
      if (step % 2 == 0)
        for (auto& x : a) x = actions.uniform(-1, 1);
      task.control_step(a);
      double s[StateDim];
      task.state(s);
      for (double x : s) r.finite = r.finite && std::isfinite(x);
      for (int j = 0; j < Physics::kNumJoints; ++j) {
        const double q = m.qpos(3 + j);
        r.worst_limit = std::max({r.worst_limit, Physics::kRangeLo[j] - q, q - Physics::kRangeHi[j]});
      }
      if (step >= penetration_from) r.worst_penetration = std::max(r.worst_penetration, -m.lowest_point());
      r.worst_drift = std::max(r.worst_drift, m.last_out_of_plane());
    }
  }
  return r;
}

struct ColourCensus {
  int orange = 0, grey = 0, sky = 0;
};

// Pixels of the orange body, the grey floor (channels within 6 of each other, value in (grey_lo, grey_hi))
// and the blue sky of an RGB frame.
inline ColourCensus colour_census(const std::vector<uint8_t>& rgb, int grey_lo, int grey_hi) {
  ColourCensus c;
  for (size_t i = 0; i + 2 < rgb.size(); i += 3) {
    const int r = rgb[i], g = rgb[i + 1], b = rgb[i + 2];
    if (r > 150 && g > 90 && g < r - 30 && b < g - 20) ++c.orange;
    if (std::abs(r - g) < 6 && std::abs(g - b) < 6 && r > grey_lo && r < grey_hi) ++c.grey;
    if (b > r + 20 && b > g + 10) ++c.sky;
  }
  return c;
}

}  // namespace dn::envs::testing
