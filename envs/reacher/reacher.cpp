#include "envs/reacher/reacher.h"

#include <cmath>
#include <numbers>

#include "envs/rewards.h"

namespace dn::envs {
namespace {

// Compiled MuJoCo model facts (shared/specs/envs_model_facts.md, reacher-easy): masses and principal
// inertias about each body's centre of mass; the capsules' long axis is the body's x axis.
constexpr double kBaseHeight = 0.01;
constexpr double kArmMass = 0.041887902;
constexpr double kArmCom = 0.06;
constexpr double kArmInertiaAxial = 2.05251e-06, kArmInertiaTransverse = 6.33136e-05;
constexpr double kHandMass = 0.035604717;
constexpr double kHandCom = 0.05;
constexpr double kHandInertiaAxial = 1.73835e-06, kHandInertiaTransverse = 3.91757e-05;
constexpr double kFingerMass = 0.0041887902;
constexpr double kFingerInertia = 1.67552e-07;
constexpr double kJointDamping = 0.01;

// MuJoCo's default joint-limit softness, solref (0.02, 1) and solimp (0.9, 0.95, 0.001), as ODE stop
// ERP and CFM for a joint of inertia `inertia`. MuJoCo's reference acceleration is -b*v - k*r with
// k = 1/(dmax*tc*zeta)^2, b = 2/(dmax*tc), mixed with impedance d, so at rest under a load the limit
// acts as a spring-damper of (k, b) * inertia * d/(1-d) (d = dmax once past the 1 mm transition).
void soft_limit_parameters(double inertia, double dt, double& erp, double& cfm) {
  const double timeconst = 0.02, dampratio = 1.0, dmax = 0.95;
  const double k = 1.0 / (dmax * dmax * timeconst * timeconst * dampratio * dampratio);
  const double b = 2.0 / (dmax * timeconst);
  const double impedance = dmax / (1.0 - dmax);
  const double kp = inertia * k * impedance, kd = inertia * b * impedance;
  erp = dt * kp / (dt * kp + kd);
  cfm = 1.0 / (dt * kp + kd);
}

dMass principal_mass(double mass, double axial, double transverse, double com_x) {
  dMass m;
  dMassSetParameters(&m, mass, 0, 0, 0, axial, transverse, transverse, 0, 0, 0);
  dMassTranslate(&m, com_x, 0, 0);
  return m;
}

void set_planar_pose(dBodyID body, double x, double y, double z, double yaw) {
  dMatrix3 r;
  dRFromAxisAndAngle(r, 0, 0, 1, yaw);
  dBodySetPosition(body, x, y, z);
  dBodySetRotation(body, r);
  dBodySetLinearVel(body, 0, 0, 0);
  dBodySetAngularVel(body, 0, 0, 0);
}

}  // namespace

ReacherPhysics::ReacherPhysics() {
  const dWorldID w = world_.id();

  arm_ = dBodyCreate(w);
  dMass arm_mass = principal_mass(kArmMass, kArmInertiaAxial, kArmInertiaTransverse, 0.0);
  dBodySetMass(arm_, &arm_mass);

  // Hand and finger are welded in MuJoCo (no joint between them): one ODE body, whose origin must be
  // its centre of mass.
  dMass hand_mass = principal_mass(kHandMass, kHandInertiaAxial, kHandInertiaTransverse, kHandCom);
  dMass finger_mass = principal_mass(kFingerMass, kFingerInertia, kFingerInertia, kFingerOffset);
  dMassAdd(&hand_mass, &finger_mass);
  hand_com_ = hand_mass.c[0];
  dMassTranslate(&hand_mass, -hand_com_, 0, 0);
  hand_ = dBodyCreate(w);
  dBodySetMass(hand_, &hand_mass);

  // Joints are created at qpos0 (both angles 0): ODE measures hinge angles from this configuration.
  set_planar_pose(arm_, kArmCom, 0, kBaseHeight, 0);
  set_planar_pose(hand_, kArmLength + hand_com_, 0, kBaseHeight, 0);
  shoulder_.create(w, arm_, nullptr, {0, 0, kBaseHeight}, {0, 0, 1}, kJointDamping);
  wrist_.create(w, hand_, arm_, {kArmLength, 0, kBaseHeight}, {0, 0, 1}, kJointDamping);

  const double wrist_inertia = hand_mass.I[10] + hand_mass.mass * hand_com_ * hand_com_;
  double erp, cfm;
  soft_limit_parameters(wrist_inertia, kTimestep, erp, cfm);
  wrist_.set_limits(-kWristLimit, kWristLimit, erp, cfm);
}

void ReacherPhysics::set_configuration(double shoulder, double wrist, double target_x, double target_y) {
  const double c1 = std::cos(shoulder), s1 = std::sin(shoulder);
  const double c12 = std::cos(shoulder + wrist), s12 = std::sin(shoulder + wrist);
  set_planar_pose(arm_, kArmCom * c1, kArmCom * s1, kBaseHeight, shoulder);
  set_planar_pose(hand_, kArmLength * c1 + hand_com_ * c12, kArmLength * s1 + hand_com_ * s12, kBaseHeight,
                  shoulder + wrist);
  shoulder_.reset_angle(shoulder);
  wrist_.reset_angle(wrist);
  target_ = {target_x, target_y};
}

void ReacherPhysics::step(double shoulder_ctrl, double wrist_ctrl) {
  shoulder_.add_torque(kGear * shoulder_ctrl);
  wrist_.add_torque(kGear * wrist_ctrl);
  world_.step(kTimestep);
  shoulder_.sync_angle();
  wrist_.sync_angle();
}

std::array<double, 3> ReacherPhysics::finger_position() const {
  dVector3 p;
  dBodyGetRelPointPos(hand_, kFingerOffset - hand_com_, 0, 0, p);
  return {p[0], p[1], p[2]};
}

std::array<double, 2> ReacherPhysics::finger_to_target() const {
  const auto f = finger_position();
  return {target_[0] - f[0], target_[1] - f[1]};
}

double ReacherPhysics::finger_to_target_distance() const {
  const auto d = finger_to_target();
  return std::hypot(d[0], d[1]);
}

double ReacherPhysics::total_mass() const {
  dMass a, h;
  dBodyGetMass(arm_, &a);
  dBodyGetMass(hand_, &h);
  return a.mass + h.mass;
}

double reacher_reward(double distance, double target_radius, double finger_radius) {
  return tolerance(distance, 0.0, target_radius + finger_radius);
}

void ReacherEasy::initialize_episode(Rng& rng) {
  // dm_control's draw order: joints in model order (shoulder unlimited: U(-pi, pi); wrist: U(limits)),
  // then the target's angle and radius.
  const double shoulder = rng.uniform(-std::numbers::pi, std::numbers::pi);
  const double wrist = rng.uniform(-ReacherPhysics::kWristLimit, ReacherPhysics::kWristLimit);
  const double angle = rng.uniform(0.0, 2.0 * std::numbers::pi);
  const double radius = rng.uniform(0.05, 0.20);
  physics_.set_configuration(shoulder, wrist, radius * std::sin(angle), radius * std::cos(angle));
}

void ReacherEasy::control_step(const double* action) { physics_.step(action[0], action[1]); }

double ReacherEasy::reward(double sensor_noise) const {
  return reacher_reward(physics_.finger_to_target_distance() + sensor_offset(sensor_noise), kTargetRadius,
                        kFingerRadius);
}

void ReacherEasy::state(double* out) const {
  const auto to_target = physics_.finger_to_target();
  const auto target = physics_.target_position();
  out[0] = physics_.shoulder_angle();
  out[1] = physics_.wrist_angle();
  out[2] = to_target[0];
  out[3] = to_target[1];
  out[4] = physics_.shoulder_velocity();
  out[5] = physics_.wrist_velocity();
  out[6] = target[0];
  out[7] = target[1];
}

namespace {

using render::Geom;
using render::Mat3;
using render::Material;
using render::Shape;

Material solid(float r, float g, float b) {
  Material m;
  m.rgba = {r, g, b, 1.0f};
  return m;
}

// Rotation whose local z axis points along yaw in the x-y plane (a capsule lying on the table).
Mat3 lying_along(double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  // columns: x = (0,0,-1), y = (-s,c,0), z = (c,s,0)
  return {0, -s, c, 0, c, s, -1, 0, 0};
}

}  // namespace

void ReacherEasy::describe_scene(render::Scene& scene, render::Camera& camera) const {
  // Denoised MDP's asset colours (envs.md §1.4, "DMDP local copy"): the blue floor is what lets the
  // video background show through; the walls and root use decoration = (.7,.5,.3).
  const Material self = solid(0.7f, 0.5f, 0.3f);
  const Material decoration = solid(0.7f, 0.5f, 0.3f);
  const Material effector = solid(0.7f, 0.4f, 0.2f);
  const Material target = solid(0.6f, 0.3f, 0.3f);
  Material grid;
  grid.rgba = {1, 1, 1, 1};
  grid.textured = true;
  grid.reflectance = 0.2f;
  grid.checker.rgb1 = {0.1f, 0.1f, 0.4f};
  grid.checker.rgb2 = {0.2f, 0.2f, 0.8f};
  grid.checker.mark_rgb = {0.1f, 0.1f, 0.4f};
  grid.checker.square = 1.0;

  scene.geoms.clear();
  scene.geoms.push_back(Geom{Shape::Plane, {0.3, 0.3, 10}, {0, 0, 0}, render::kIdentity, grid});
  // Walls: 4 cm tall strips facing inward.
  scene.geoms.push_back(Geom{Shape::Plane, {0.02, 0.3, 0.02}, {-0.3, 0, 0.02}, {0, 0, 1, 0, 1, 0, -1, 0, 0}, decoration});
  scene.geoms.push_back(Geom{Shape::Plane, {0.02, 0.3, 0.02}, {0.3, 0, 0.02}, {0, 0, -1, 0, 1, 0, 1, 0, 0}, decoration});
  scene.geoms.push_back(Geom{Shape::Plane, {0.3, 0.02, 0.02}, {0, -0.3, 0.02}, {1, 0, 0, 0, 0, 1, 0, -1, 0}, decoration});
  scene.geoms.push_back(Geom{Shape::Plane, {0.3, 0.02, 0.02}, {0, 0.3, 0.02}, {1, 0, 0, 0, 0, -1, 0, 1, 0}, decoration});
  scene.geoms.push_back(Geom{Shape::Cylinder, {0.011, 0.01, 0}, {0, 0, 0.01}, render::kIdentity, decoration});

  const double q1 = physics_.shoulder_angle(), q12 = q1 + physics_.wrist_angle();
  const double c1 = std::cos(q1), s1 = std::sin(q1), c12 = std::cos(q12), s12 = std::sin(q12);
  const double wx = ReacherPhysics::kArmLength * c1, wy = ReacherPhysics::kArmLength * s1;
  scene.geoms.push_back(Geom{Shape::Capsule, {0.01, 0.06, 0}, {0.06 * c1, 0.06 * s1, 0.01}, lying_along(q1), self});
  scene.geoms.push_back(Geom{Shape::Capsule, {0.01, 0.05, 0}, {wx + 0.05 * c12, wy + 0.05 * s12, 0.01}, lying_along(q12), self});
  const auto finger = physics_.finger_position();
  scene.geoms.push_back(Geom{Shape::Sphere, {kFingerRadius, 0, 0}, finger, render::kIdentity, effector});
  const auto t = physics_.target_position();
  scene.geoms.push_back(Geom{Shape::Sphere, {kTargetRadius, 0, 0}, {t[0], t[1], 0.01}, render::kIdentity, target});

  scene.lights.assign(1, render::Light{});  // MuJoCo defaults: spot at (0,0,1) pointing down
  scene.skybox.mark_seed = 0x5eac4e7;

  // Camera 0 "fixed": straight down from 0.75 m; near/far = 0.01/50 x the model extent 0.66.
  camera.pos = {0, 0, 0.75};
  camera.rot = render::kIdentity;
  camera.fovy_deg = 45.0;
  camera.znear = 0.01 * 0.66;
  camera.zfar = 50.0 * 0.66;
}

}  // namespace dn::envs
