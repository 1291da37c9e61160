// DeepMind Control's walker (dm_control/suite/walker.{xml,py}) in ODE: a planar biped (torso, two
// thigh-leg-foot chains) rewarded for standing tall, upright and moving forward at 1 m/s.
// See shared/specs/envs.md §3 and envs/physics/planar.h for the port.
#pragma once

#include <array>

#include "envs/physics/planar.h"
#include "envs/task.h"

namespace dn::envs {

// Bodies (MuJoCo order): torso, right_thigh, right_leg, right_foot, left_thigh, left_leg, left_foot.
// MuJoCo's qpos order: rootz, rootx, rooty, right hip/knee/ankle, left hip/knee/ankle.
class WalkerPhysics {
 public:
  static constexpr double kTimestep = 0.0025;
  static constexpr int kSubsteps = 10;
  static constexpr int kNumJoints = 6;
  static constexpr int kNq = 9;
  static const std::array<double, kNumJoints> kRangeLo, kRangeHi;

  WalkerPhysics();

  // qpos in MuJoCo's order (rootz, rootx, rooty, joints); velocities zero.
  void set_qpos(const std::array<double, kNq>& qpos);
  void step(const double* ctrl) { model_.step(ctrl); }
  double qpos(int i) const;  // MuJoCo order
  double qvel(int i) const;  // MuJoCo order
  double torso_height() const { return model_.body_origin(0).z; }
  double torso_upright() const { return std::cos(model_.body_pitch(0)); }
  double horizontal_velocity() const { return model_.com_velocity().x; }
  // (xmat.xx, xmat.xz) of the 7 bodies = (cos pitch, sin pitch).
  void orientations(double* out14) const;
  planar::PlanarModel& model() { return model_; }
  const planar::PlanarModel& model() const { return model_; }

 private:
  planar::PlanarModel model_;
};

// walker-walk: stand * (5 * move + 1) / 6 with move_speed 1.
class WalkerWalk final : public Task {
 public:
  static constexpr double kStandHeight = 1.2;
  static constexpr double kMoveSpeed = 1.0;

  int action_dim() const override { return 6; }
  int state_dim() const override { return 24; }
  double physics_timestep() const override { return WalkerPhysics::kTimestep; }
  int physics_steps_per_control_step() const override { return WalkerPhysics::kSubsteps; }
  void initialize_episode(Rng& rng) override;
  void control_step(const double* action) override;
  double reward(double sensor_noise) const override;
  double sensor_offset(double sensor_noise) const override { return 1.2 * sensor_noise; }
  BackgroundMask background_mask() const override { return BackgroundMask::BlueAmongGreatest; }
  // DMC's observation: orientations (14), height (1), velocity = qvel (9, MuJoCo order).
  void state(double* out) const override;
  void describe_scene(render::Scene& scene, render::Camera& camera) const override;

  WalkerPhysics& physics() { return physics_; }
  const WalkerPhysics& physics() const { return physics_; }

 private:
  WalkerPhysics physics_;
};

// The walk reward from torso height, upright (= cos pitch) and the COM's horizontal velocity.
double walker_reward(double height, double upright, double horizontal_velocity, double move_speed = 1.0);

}  // namespace dn::envs
