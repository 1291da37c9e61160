#include "envs/walker/walker.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "envs/rewards.h"

namespace dn::envs {
namespace {

using planar::BodySpec;
using planar::CapsuleSpec;
using planar::P2;

// The compiled MuJoCo model (envs_model_facts.md, envs.md §3.2-3.5): density-1000 capsules, inertias
// about each COM in the body frame (the feet's principal axes turned so their long axis is x).
planar::ModelSpec walker_spec() {
  planar::ModelSpec s;
  s.timestep = WalkerPhysics::kTimestep;
  BodySpec torso;
  torso.name = "torso";
  torso.pos = {0, 1.3};
  torso.mass = 10.673037;
  torso.ixx = 0.443156, torso.iyy = 0.443156, torso.izz = 0.0254449;
  s.bodies.push_back(torso);
  for (int side = 0; side < 2; ++side) {
    const double y = side == 0 ? -0.05 : 0.05;
    const int base = static_cast<int>(s.bodies.size());
    auto joint = [&](BodySpec& b, double lo, double hi, double gear) {
      b.axis_sign = -1;  // class walker: axis (0, -1, 0)
      b.range_lo = lo, b.range_hi = hi;
      b.damping = 0.1, b.armature = 0.01, b.gear = gear;
      b.y_offset = y;
    };
    BodySpec thigh;
    thigh.name = side == 0 ? "right_thigh" : "left_thigh";
    thigh.parent = 0;
    thigh.pos = {0, -0.3};
    thigh.mass = 4.0578905;
    thigh.com = {0, -0.225};
    thigh.ixx = 0.0932988, thigh.iyy = 0.0932988, thigh.izz = 0.00494146;
    thigh.anchor = {0, 0};
    joint(thigh, -0.34906585, 1.7453293, 100);
    BodySpec leg;
    leg.name = side == 0 ? "right_leg" : "left_leg";
    leg.parent = base;
    leg.pos = {0, -0.7};
    leg.mass = 2.7813567;
    leg.ixx = 0.0723025, leg.iyy = 0.0723025, leg.izz = 0.00218219;
    leg.anchor = {0, 0.25};
    joint(leg, -2.6179939, 0, 50);
    BodySpec foot;
    foot.name = side == 0 ? "right_foot" : "left_foot";
    foot.parent = base + 1;
    foot.pos = {0.06, -0.25};
    foot.mass = 2.0943951;
    foot.ixx = 0.00248709, foot.iyy = 0.0139408, foot.izz = 0.0139408;
    foot.anchor = {-0.06, 0};
    joint(foot, -0.78539816, 0.78539816, 20);
    s.bodies.push_back(thigh);
    s.bodies.push_back(leg);
    s.bodies.push_back(foot);
  }
  // Robot geoms: contype 1, conaffinity 0 (they touch only the floor), friction 0.7.
  auto capsule = [](int body, P2 center, P2 axis, double radius, double half_length) {
    CapsuleSpec c;
    c.body = body;
    c.center = center;
    c.axis = axis;
    c.radius = radius;
    c.half_length = half_length;
    c.contype = 1;
    c.conaffinity = 0;
    c.friction = 0.7;
    return c;
  };
  s.capsules.push_back(capsule(0, {0, 0}, {0, 1}, 0.07, 0.3));
  for (int side = 0; side < 2; ++side) {
    const int base = 1 + 3 * side;
    s.capsules.push_back(capsule(base, {0, -0.225}, {0, 1}, 0.05, 0.225));
    s.capsules.push_back(capsule(base + 1, {0, 0}, {0, 1}, 0.04, 0.25));
    s.capsules.push_back(capsule(base + 2, {0, 0}, {1, 0}, 0.05, 0.1));
  }
  s.floor_friction = 0.7;
  s.floor_contype = s.floor_conaffinity = 1;
  // Walker's joint defaults: solimplimit (0, 0.99, 0.01), solreflimit (0.02, 1); contacts default.
  s.limit_soft = planar::SoftParams{0.02, 1.0, 0.0, 0.99, 0.01, 0.5, 2.0};
  s.contact_soft = planar::SoftParams{};
  return s;
}

}  // namespace

const std::array<double, WalkerPhysics::kNumJoints> WalkerPhysics::kRangeLo = {
    -0.34906585, -2.6179939, -0.78539816, -0.34906585, -2.6179939, -0.78539816};
const std::array<double, WalkerPhysics::kNumJoints> WalkerPhysics::kRangeHi = {
    1.7453293, 0, 0.78539816, 1.7453293, 0, 0.78539816};

WalkerPhysics::WalkerPhysics() : model_(walker_spec()) {}

// PlanarModel's order is (x, z, pitch, joints); MuJoCo's walker has (z, x, pitch, joints).
void WalkerPhysics::set_qpos(const std::array<double, kNq>& qpos) {
  std::array<double, kNq> q = qpos;
  std::swap(q[0], q[1]);
  model_.set_qpos(q.data());
}

double WalkerPhysics::qpos(int i) const { return model_.qpos(i == 0 ? 1 : i == 1 ? 0 : i); }
double WalkerPhysics::qvel(int i) const { return model_.qvel(i == 0 ? 1 : i == 1 ? 0 : i); }

void WalkerPhysics::orientations(double* out) const {
  for (int b = 0; b < model_.num_bodies(); ++b) {
    const double pitch = model_.body_pitch(b);
    *out++ = std::cos(pitch);
    *out++ = std::sin(pitch);
  }
}

double walker_reward(double height, double upright, double horizontal_velocity, double move_speed) {
  const double inf = std::numeric_limits<double>::infinity();
  const double standing = tolerance(height, WalkerWalk::kStandHeight, inf, WalkerWalk::kStandHeight / 2);
  const double upright_term = (1 + upright) / 2;
  const double stand = (3 * standing + upright_term) / 4;
  const double move = tolerance(horizontal_velocity, move_speed, inf, move_speed / 2, Sigmoid::Linear, 0.5);
  return stand * (5 * move + 1) / 6;
}

void WalkerWalk::initialize_episode(Rng& rng) {
  // randomize_limited_and_rotational_joints in model order: rootz and rootx (unlimited slides) stay 0,
  // rooty ~ U(-pi, pi), each leg joint ~ U(range). Zero velocities, no settling.
  std::array<double, WalkerPhysics::kNq> qpos{};
  qpos[2] = rng.uniform(-std::numbers::pi, std::numbers::pi);
  for (int j = 0; j < WalkerPhysics::kNumJoints; ++j)
    qpos[3 + j] = rng.uniform(WalkerPhysics::kRangeLo[j], WalkerPhysics::kRangeHi[j]);
  physics_.set_qpos(qpos);
}

void WalkerWalk::control_step(const double* action) {
  for (int i = 0; i < WalkerPhysics::kSubsteps; ++i) physics_.step(action);
}

double WalkerWalk::reward(double sensor_noise) const {
  return walker_reward(physics_.torso_height() + sensor_offset(sensor_noise), physics_.torso_upright(),
                       physics_.horizontal_velocity(), kMoveSpeed);
}

void WalkerWalk::state(double* out) const {
  physics_.orientations(out);
  out[14] = physics_.torso_height();
  for (int i = 0; i < WalkerPhysics::kNq; ++i) out[15 + i] = physics_.qvel(i);
}

void WalkerWalk::describe_scene(render::Scene& scene, render::Camera& camera) const {
  render::Material self;
  self.rgba = {0.7f, 0.5f, 0.3f, 1.0f};
  scene.geoms.clear();
  scene.geoms.push_back(
      render::Geom{render::Shape::Plane, {250, 0.8, 0.2}, {248, 0, 0}, render::kIdentity, planar::white_floor_grid()});
  planar::append_capsules(physics_.model(), self, scene.geoms);

  // trackcom camera and light (envs.md §1.5): qpos0 offsets from the whole-body COM (y of the COM is 0).
  const planar::P2 com = physics_.model().com();
  render::Light light;
  light.pos = {com.x - 0.00881, 0, com.z + 2.52766};
  light.dir = {0, 0, -1};
  scene.lights.assign(1, light);
  scene.skybox.mark_seed = 0x3a1ce7;

  // Camera 0 "side": euler (60, 0, 0): looks along (0, .866, -.5), image up (0, .5, .866).
  const double c = 0.5, s = std::sqrt(3.0) / 2;
  camera.pos = {com.x - 0.00881, -2.0, com.z + 1.22766};
  camera.rot = {1, 0, 0, 0, c, -s, 0, s, c};
  camera.fovy_deg = 45.0;
  camera.znear = 0.02;
  camera.zfar = 100.0;
}

}  // namespace dn::envs
