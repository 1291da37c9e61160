// DeepMind Control's reacher (dm_control/suite/reacher.{xml,py}) in ODE: a two-link planar arm on a
// table, driven by two motors, that must touch a randomly placed target. See shared/specs/envs.md §4.
#pragma once

#include <array>

#include "envs/physics/ode_world.h"
#include "envs/task.h"

namespace dn::envs {

// Bodies, joints and domain queries. Contacts are disabled in the original, so there are no geoms:
// the arm only needs its masses and hinges, and the renderer draws the shapes.
class ReacherPhysics {
 public:
  static constexpr double kTimestep = 0.02;
  static constexpr double kGear = 0.05;  // N*m per unit of control
  static constexpr double kWristLimit = 2.792526803190927;  // 160 degrees
  static constexpr double kArmLength = 0.12;     // shoulder to wrist
  static constexpr double kFingerOffset = 0.12;  // wrist to finger centre

  ReacherPhysics();

  // Place the arm at joint angles (shoulder, wrist) with zero velocity, and the target at (x, y).
  void set_configuration(double shoulder, double wrist, double target_x, double target_y);
  void step(double shoulder_ctrl, double wrist_ctrl);

  double shoulder_angle() const { return shoulder_.angle_unwrapped; }
  double wrist_angle() const { return wrist_.angle_unwrapped; }
  double shoulder_velocity() const { return shoulder_.rate(); }
  double wrist_velocity() const { return wrist_.rate(); }
  std::array<double, 3> finger_position() const;
  std::array<double, 2> target_position() const { return target_; }
  // target.xy - finger.xy, as dm_control's finger_to_target.
  std::array<double, 2> finger_to_target() const;
  double finger_to_target_distance() const;
  double total_mass() const;

 private:
  OdeWorld world_;
  dBodyID arm_ = nullptr;
  dBodyID hand_ = nullptr;  // the hand with the finger welded on, as one rigid body
  double hand_com_ = 0.0;   // centre of mass of hand+finger along the hand's x axis, from the wrist
  DampedHinge shoulder_;
  DampedHinge wrist_;
  std::array<double, 2> target_{0.0, 0.0};
};

// reacher-easy: sparse reward 1 when the finger is within target radius + finger radius (0.06 m).
class ReacherEasy final : public Task {
 public:
  static constexpr double kTargetRadius = 0.05;
  static constexpr double kFingerRadius = 0.01;

  int action_dim() const override { return 2; }
  int state_dim() const override { return 8; }
  double physics_timestep() const override { return ReacherPhysics::kTimestep; }
  int physics_steps_per_control_step() const override { return 1; }
  void initialize_episode(Rng& rng) override;
  void control_step(const double* action) override;
  double reward(double sensor_noise) const override;
  double sensor_offset(double sensor_noise) const override { return sensor_noise * (kTargetRadius + kFingerRadius); }
  // shoulder, wrist, finger_to_target x, y, shoulder velocity, wrist velocity, target x, y.
  void state(double* out) const override;
  void describe_scene(render::Scene& scene, render::Camera& camera) const override;

  ReacherPhysics& physics() { return physics_; }
  const ReacherPhysics& physics() const { return physics_; }

 private:
  ReacherPhysics physics_;
};

// The sparse reacher reward for a finger-to-target distance.
double reacher_reward(double distance, double target_radius, double finger_radius);

}  // namespace dn::envs
