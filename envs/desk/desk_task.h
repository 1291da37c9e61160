// RoboDesk with a TV, task tv_green_hue (Denoised MDP's desk_tv_green_hue_{noisy,noiseless}; envs.md
// §5, algorithm.md §5.2) in ODE: the Panda (desk_arm.h) in front of the interactive left desk, whose
// red, green and blue buttons each turn on a light; three movable objects; the TV whose green hue
// follows the (noisy) green-button reading; two decorative desks. The distractors are DeskNoise's.
//
// Physics per control step (one RoboDesk "inner step"): targets from the action (IK), then 10 steps of
// 0.002 s. Reward per control step, clipped to [0, 1]:
//   0.5 tv_green_mean + 0.25 clip(1 - |ee - green_button|, 0, 1) + 0.25 [green light q < -0.00453].
// Episodes: 1000 control steps, action repeat 2 (500 agent steps); 96x96 pixels rendered at 180x180,
// cropped and resized as RD-TV does.
//
// Simplified against the MuJoCo model: the drawer and the slide are not simulated (they are drawn, and
// collide, as static boxes at their randomised reset positions); buttons are ODE sliders with the
// 10 N/m spring and 1 N s/m damper as explicit forces and no gravity (it cancels in MuJoCo), and a
// light joint equals its button joint (MuJoCo's equality constraint); desks, bins, lights and the TV
// are boxes and cylinders (no meshes or wood/metal textures: flat colours at the textures' means).
// With the distractors on, RoboDesk drives every light's overlay from its noisy reading; DeskNoise has
// the green reading only, so the red and blue overlays follow their noise-free readings -q / 0.005.
// Renders use supersample 2 (4 samples per pixel, as MuJoCo's offsamples 4).
//
// state() layout (kStateDim = 36):
//   [0, 9)   robot joint positions (joints 1-7 in rad, left and right finger in m)
//   [9, 18)  robot joint velocities
//   [18, 27) object positions: ball, upright block, flat block (x, y, z each, world m)
//   [27, 30) button joint positions: red, green, blue (m, 0 at rest, -0.005 fully pressed)
//   [30, 33) light joint positions: red, green, blue (equal to the buttons')
//   [33, 36) end-effector site position (world m)
#pragma once

#include <ode/ode.h>

#include <array>
#include <memory>

#include "envs/desk/desk_arm.h"
#include "envs/desk/desk_noise.h"
#include "envs/environment.h"
#include "envs/physics/ode_world.h"
#include "envs/task.h"

namespace dn::envs::desk {

enum ButtonColour { kRed = 0, kGreen = 1, kBlue = 2 };

// The simulated desk: robot, buttons, objects and the static desk, bin and slide/drawer boxes.
class DeskPhysics {
 public:
  static constexpr double kTimestep = 0.002;
  static constexpr int kSubsteps = 10;
  static constexpr int kObjects = 3;  // ball, upright block, flat block
  static constexpr double kButtonTravel = 0.005, kButtonStiffness = 10, kButtonDamping = 1, kButtonMass = 0.02;
  static constexpr double kPressedThreshold = -0.00453;
  static constexpr Vec3 kGreenButton{-0.25, 0.625, 0.76};  // the static body the reward measures to

  DeskPhysics();
  ~DeskPhysics();
  DeskPhysics(const DeskPhysics&) = delete;
  DeskPhysics& operator=(const DeskPhysics&) = delete;

  // RoboDesk's reset (§5.8): drawer, slide, flat block, ball, upright block, then robot joints
  // (mean pose + 0.15 U(ctrlrange)); buttons at rest; all velocities zero.
  void reset(Rng& rng);
  // Place the robot at q (clipped to the joint ranges), velocities zero; objects keep their state.
  void set_robot(const double* q) { arm_->set_configuration(q); }
  // One control step: servo targets from the action (5 values in [-1, 1]) and 10 physics steps.
  void control_step(const double* action);
  // One physics step holding servo targets `ctrl`.
  void physics_step(const std::array<double, Panda::kJoints>& ctrl);

  const PandaArm& arm() const { return *arm_; }
  Vec3 end_effector() const { return arm_->end_effector(); }
  double button_q(int colour) const;
  double light_q(int colour) const { return button_q(colour); }
  bool pressed(int colour) const { return light_q(colour) < kPressedThreshold; }
  Frame object_frame(int i) const;
  double drawer_q() const { return drawer_q_; }
  double slide_q() const { return slide_q_; }

 private:
  void collide();
  static void near_callback(void* data, dGeomID a, dGeomID b);

  OdeWorld world_;
  dSpaceID space_ = nullptr;
  dJointGroupID contacts_ = nullptr;
  std::unique_ptr<PandaArm> arm_;
  std::array<dBodyID, 3> caps_{};
  std::array<dJointID, 3> button_joints_{};
  std::array<dBodyID, kObjects> objects_{};
  dGeomID slide_geom_ = nullptr, drawer_geom_ = nullptr;
  double drawer_q_ = 0, slide_q_ = 0;
};

class DeskTvGreenHue final : public Task {
 public:
  static constexpr int kStateDim = 36;
  static constexpr int kRenderSize = 180;  // min(480, int(96 / 64 * 120))
  static constexpr int kImageSize = 96;

  explicit DeskTvGreenHue(const DeskNoiseConfig& noise, Rng noise_rng);

  // The episode settings Denoised MDP uses for the desk.
  static EnvConfig env_config();

  int action_dim() const override { return 5; }
  int state_dim() const override { return kStateDim; }
  double physics_timestep() const override { return DeskPhysics::kTimestep; }
  int physics_steps_per_control_step() const override { return DeskPhysics::kSubsteps; }
  void initialize_episode(Rng& rng) override;
  void control_step(const double* action) override;
  double reward(double sensor_noise) const override;
  double sensor_offset(double) const override { return 0.0; }
  void state(double* out) const override;
  void describe_scene(render::Scene& scene, render::Camera& camera) const override;

  std::vector<std::string> noise_state_names() const override { return noise_.noise_state_names(); }
  void noise_state(double* out) const override { noise_.noise_state(out); }
  void save_random_state(std::vector<uint64_t>& out) const override { noise_.save_state(out); }
  void load_random_state(const uint64_t*& in) override { noise_.load_state(in); }
  // RD-TV's crop (rows 39..179 of the 180x180 render) and PIL LANCZOS resize to 96x96 (desk_image.h).
  void finish_frame(const uint8_t* rendered, int rendered_width, int rendered_height, uint8_t* out, int width,
                    int height) const override;

  // The reward's terms.
  double distance_reward() const;
  double tv_reward() const { return noise_.tv_green_mean(); }

  DeskPhysics& physics() { return physics_; }
  const DeskPhysics& physics() const { return physics_; }
  const DeskNoise& noise() const { return noise_; }

 private:
  DeskPhysics physics_;
  DeskNoise noise_;
};

}  // namespace dn::envs::desk
