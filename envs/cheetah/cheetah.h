// DeepMind Control's cheetah (dm_control/suite/cheetah.{xml,py}) in ODE: a planar two-legged runner
// rewarded for forward speed. See shared/specs/envs.md §2 and envs/physics/planar.h for the port.
#pragma once

#include <array>

#include "envs/physics/planar.h"
#include "envs/task.h"

namespace dn::envs {

// Bodies (MuJoCo order): torso, bthigh, bshin, bfoot, fthigh, fshin, ffoot. qpos/qvel order as MuJoCo:
// rootx, rootz, rooty, bthigh, bshin, bfoot, fthigh, fshin, ffoot.
class CheetahPhysics {
 public:
  static constexpr double kTimestep = 0.01;
  static constexpr int kNumJoints = 6;
  static constexpr int kNq = 9;
  static const std::array<double, kNumJoints> kRangeLo, kRangeHi;

  CheetahPhysics();

  void set_qpos(const std::array<double, kNq>& qpos) { model_.set_qpos(qpos.data()); }
  void step(const double* ctrl) { model_.step(ctrl); }
  double qpos(int i) const { return model_.qpos(i); }
  double qvel(int i) const { return model_.qvel(i); }
  // torso_subtreelinvel.x: the whole body's centre-of-mass velocity along x.
  double speed() const { return model_.com_velocity().x; }
  planar::PlanarModel& model() { return model_; }
  const planar::PlanarModel& model() const { return model_; }

 private:
  planar::PlanarModel model_;
};

// cheetah-run: reward clip(speed / 10, 0, 1).
class CheetahRun final : public Task {
 public:
  int action_dim() const override { return 6; }
  int state_dim() const override { return 17; }
  double physics_timestep() const override { return CheetahPhysics::kTimestep; }
  int physics_steps_per_control_step() const override { return 1; }
  void initialize_episode(Rng& rng) override;
  void control_step(const double* action) override { physics_.step(action); }
  double reward(double sensor_noise) const override;
  double sensor_offset(double sensor_noise) const override { return 10.0 * sensor_noise; }
  // DMC's observation: position = qpos[1:] (rootz, rooty, 6 joints), velocity = qvel (9).
  void state(double* out) const override;
  void describe_scene(render::Scene& scene, render::Camera& camera) const override;

  CheetahPhysics& physics() { return physics_; }
  const CheetahPhysics& physics() const { return physics_; }

 private:
  CheetahPhysics physics_;
};

double cheetah_reward(double speed);

}  // namespace dn::envs
