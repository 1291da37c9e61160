// Camera jitter (Denoised MDP envs/utils.py SmoothRandomWalker): the observation is translated by a
// smooth 2-D random walk, 120 px per unit, with a black border. Reset every episode; stepped once per
// control step. The official code draws the accelerations from torch's global RNG; here every draw
// comes from the env's own seeded stream. The same walk in 3-D (SmoothRandomWalk3) shakes the desk
// camera (envs/desk/desk_noise.h).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "envs/distractors/distractor.h"

namespace dn::envs {

struct SmoothRandomWalkConfig {
  double pull = 0.1;          // acceleration towards 0 once |p| >= pull_radius
  double pull_radius = 0.075;
  double accel_std = 0.005;
  double velocity_decay = 0.9;
  double time_scale = 0.5;    // speed_factor
  double pixels_per_unit = 120.0;
};

// The walk in D dimensions: p starts at N(0, I) * pull_radius / sqrt(D), v at N(0, I) * accel_std; each
// step draws a ~ N(0, I) * accel_std (replaced by -pull * p once |p| >= pull_radius), then
// v <- (v + time_scale * a) * velocity_decay^time_scale and p <- p + time_scale * v.
// D = 2 is the image-space camera jitter; D = 3 is the desk camera's lookfrom/lookat shake.
template <int D>
class SmoothRandomWalkN {
 public:
  static_assert(D >= 1);
  using Vec = std::array<double, D>;

  SmoothRandomWalkN(const SmoothRandomWalkConfig& config, Rng rng) : config_(config), rng_(rng) {}
  void reset();
  void step();
  // Current offset in pixels (x right, y down).
  std::array<double, 2> offset_pixels() const
    requires(D == 2)
  {
    return {config_.pixels_per_unit * p_[0], config_.pixels_per_unit * p_[1]};
  }
  const Vec& position() const { return p_; }
  const Vec& velocity() const { return v_; }
  // Rng state, then p, then v.
  void save(std::vector<uint64_t>& out) const;
  void load(const uint64_t*& in);

 private:
  SmoothRandomWalkConfig config_;
  Rng rng_;
  Vec p_{}, v_{};
};

extern template class SmoothRandomWalkN<2>;
extern template class SmoothRandomWalkN<3>;
using SmoothRandomWalk = SmoothRandomWalkN<2>;
using SmoothRandomWalk3 = SmoothRandomWalkN<3>;

// Translate an RGB frame by (dx, dy) pixels with bilinear interpolation and a black border.
void translate_frame(uint8_t* rgb, int width, int height, double dx, double dy);

class CameraJitter final : public Distractor {
 public:
  CameraJitter(const SmoothRandomWalkConfig& config, Rng rng) : walk_(config, rng) {}
  void reset() override { walk_.reset(); }
  void advance() override { walk_.step(); }
  void apply(uint8_t* rgb, int width, int height) override;
  std::vector<std::string> noise_state_names() const override { return {"jitter/x_px", "jitter/y_px"}; }
  void noise_state(double* out) const override;
  void save_state(std::vector<uint64_t>& out) const override { walk_.save(out); }
  void load_state(const uint64_t*& in) override { walk_.load(in); }
  const SmoothRandomWalk& walk() const { return walk_; }

 private:
  SmoothRandomWalk walk_;
};

}  // namespace dn::envs
