// The RoboDesk robot (envs.md §5.4-§5.5): a Franka Emika Panda with 7 revolute joints and a two-finger
// gripper (2 prismatic joints) in ODE, driven as RoboDesk drives it: each control step moves an
// inverse-kinematics target for the end-effector site by 1 cm per unit of action[0:3], turns the wrist
// by 0.02 * action[3] of its control range, and sets the gripper opening from action[4]; MuJoCo-style
// position servos then track the joint targets.
//
// What is exact: the kinematic chain (body offsets, quaternions, joint axes, the end-effector site),
// joint ranges, servo gains kp, force ranges, control ranges and joint damping, the link masses and full
// inertia tensors (compiled MuJoCo values), and RoboDesk's IK (dm_control's qpos_from_site_pose with
// joints 1-6, damped least squares with lambda 0.03 above 10 cm of error, else least squares; progress
// threshold 20, update norm <= 2, 100 iterations at most).
//
// Simplified:
// * Gravity compensation by switching gravity off on every robot body (dBodySetGravityMode 0), as the
//   porting guide suggests; MuJoCo's qfrc_bias also cancels Coriolis forces, which are not cancelled
//   here (they are tiny at these joint speeds).
// * Servo and damping through one ODE angular (linear for fingers) motor per joint: target velocity
//   clip(kp (ctrl - q), +-forcerange) / damping with constraint-force mixing 1/damping and unbounded
//   force, i.e. tau = servo - damping * qdot with the damping implicit, as MuJoCo integrates it.
//   The fingers' armature (5) is not modelled.
// * Shapes: the links are capsules/cylinders along the bones between the joint origins (no meshes).
//   Only the hand (a box) and the two fingers (two boxes each) collide; the other links are visual.
// * Reset joint angles are clipped into the joint ranges (MuJoCo lets the limit push them back).
#pragma once

#include <ode/ode.h>

#include <array>
#include <vector>

#include "envs/physics/ode_world.h"
#include "envs/render/scene.h"

namespace dn::envs::desk {

using render::Mat3;
using render::Vec3;

struct Frame {
  Mat3 rot = render::kIdentity;  // columns: the frame's axes in world coordinates
  Vec3 pos{0, 0, 0};
};

// The Panda's kinematics, constants and the RoboDesk IK. Joint vector q: joints 1-7 (rad), then the
// left and right finger openings (m).
struct Panda {
  static constexpr int kJoints = 9;
  static constexpr int kArmJoints = 7;
  static constexpr int kBodies = 9;  // links 1-7, left finger, right finger
  static constexpr int kIkJoints = 6;

  static const std::array<double, kJoints> kJointLow, kJointHigh;  // joint ranges
  static const std::array<double, kJoints> kCtrlLow, kCtrlHigh;    // actuator control ranges
  static const std::array<double, kJoints> kKp, kForceLimit, kDamping;
  static const std::array<double, kJoints> kInitPose;  // RoboDesk's mean initial joint positions
  static constexpr double kEndEffectorScale = 0.01;    // m of IK target per unit action
  static constexpr double kWristScale = 0.02;          // fraction of the wrist's control range per unit action

  // World frames of the base (link0), links 1-7 and the fingers (MuJoCo body frames, not COMs) and the
  // end-effector site position for joint vector q.
  static Frame base();
  static void forward(const double* q, std::array<Frame, kBodies>& bodies, Vec3& end_effector);
  static Vec3 end_effector(const double* q);
  // The position Jacobian (3 x 6, row-major) of the end-effector site with respect to joints 1-6.
  static void jacobian(const double* q, double* jac);
  // RoboDesk's _ik: moves q[0..5] in place towards placing the site at `target`; returns the final
  // distance to the target.
  static double solve_ik(double* q, const Vec3& target);
  // The servo targets RoboDesk computes from an action (5 values in [-1, 1]) at joint state q and
  // end-effector position ee: IK for joints 1-6, relative wrist, absolute gripper; clipped to the
  // control ranges.
  static std::array<double, kJoints> targets_from_action(const double* q, const Vec3& ee, const double* action);
};

// One robot geom (visual, and colliding when `collides`), in its body's MuJoCo frame.
struct PandaGeom {
  int body;  // -1 = the fixed base (link0), else 0..8 as in Panda::forward
  render::Shape shape;
  Vec3 size;
  Vec3 pos;
  Mat3 rot;
  bool collides;
};
const std::vector<PandaGeom>& panda_geoms();

// The Panda in an ODE world: 9 bodies (COM-centred, gravity off), hinge and slider joints with limits,
// one servo motor per joint, and the colliding geoms in `space`. Each geom's data pointer is `tag`.
class PandaArm {
 public:
  PandaArm(dWorldID world, dSpaceID space, void* tag);
  PandaArm(const PandaArm&) = delete;
  PandaArm& operator=(const PandaArm&) = delete;

  // Place the robot at joint positions q (clipped to the joint ranges) with zero velocity.
  void set_configuration(const double* q);
  // Before one physics step: the servo torques for targets (clipped to the control ranges).
  void apply_servos(const std::array<double, Panda::kJoints>& ctrl);
  // After one physics step.
  void sync();

  const std::array<double, Panda::kJoints>& qpos() const { return q_; }
  std::array<double, Panda::kJoints> qvel() const;
  // The site from the simulated link-7 body (equal to Panda::end_effector(qpos()) up to joint drift).
  Vec3 end_effector() const;
  // World frame (MuJoCo body frame) of body i (0..8) from the simulation.
  Frame body_frame(int i) const;
  dBodyID body(int i) const { return bodies_[static_cast<size_t>(i)]; }
  bool is_robot_body(dBodyID b) const;

  // Appends the robot's visual geoms at the simulated pose.
  void describe(std::vector<render::Geom>& geoms, const render::Material& material) const;

 private:
  std::array<dBodyID, Panda::kBodies> bodies_{};
  std::array<Vec3, Panda::kBodies> com_{};  // COM in the body frame
  std::array<DampedHinge, Panda::kArmJoints> hinges_{};
  std::array<dJointID, 2> sliders_{}, finger_motors_{};
  std::array<double, Panda::kJoints> q_{};
};

}  // namespace dn::envs::desk
