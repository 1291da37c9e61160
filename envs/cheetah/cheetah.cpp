#include "envs/cheetah/cheetah.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "envs/rewards.h"

namespace dn::envs {
namespace {

using planar::BodySpec;
using planar::CapsuleSpec;
using planar::P2;

constexpr double kDeg = std::numbers::pi / 180.0;

// The compiled MuJoCo model (envs_model_facts.md, envs.md §2.3-2.6): masses already scaled to 14 kg,
// inertias about each body's COM in the body frame. Joint ranges are MuJoCo's compiled radians.
planar::ModelSpec cheetah_spec() {
  planar::ModelSpec s;
  s.timestep = CheetahPhysics::kTimestep;
  auto leg = [](const char* name, int parent, P2 pos, double mass, P2 com, double ixx, double iyy, double izz,
                double ixz, double lo, double hi, double stiffness, double damping, double gear) {
    BodySpec b;
    b.name = name;
    b.parent = parent;
    b.pos = pos;
    b.mass = mass;
    b.com = com;
    b.ixx = ixx, b.iyy = iyy, b.izz = izz, b.ixz = ixz;
    b.anchor = {0, 0};
    b.axis_sign = 1;
    b.range_lo = lo, b.range_hi = hi;
    b.stiffness = stiffness, b.damping = damping, b.armature = 0.1, b.gear = gear;
    return b;
  };
  BodySpec torso;
  torso.name = "torso";
  torso.pos = {0, 0.7};
  torso.mass = 6.2502092;
  torso.com = {0.15239, 0.0253983};
  torso.ixx = 0.0252186, torso.iyy = 0.897118, torso.izz = 0.878398, torso.ixz = -0.0792518;
  s.bodies.push_back(torso);
  s.bodies.push_back(leg("bthigh", 0, {-0.5, 0}, 1.5435146, {0.1, -0.13}, 0.0110571, 0.0168443, 0.00736331,
                         0.00740739, -0.52359878, 1.0471976, 240, 6, 120));
  s.bodies.push_back(leg("bshin", 1, {0.16, -0.25}, 1.5874477, {-0.14, -0.07}, 0.00482114, 0.0182674, 0.0150688,
                         -0.00655819, -0.87266463, 0.87266463, 180, 4.5, 90));
  s.bodies.push_back(leg("bfoot", 2, {-0.28, -0.14}, 1.0953975, {0.03, -0.097}, 0.00600071, 0.00635242,
                         0.00145363, 0.00131263, -4.0142573, 0.87266463, 120, 3, 60));
  s.bodies.push_back(leg("fthigh", 0, {0.5, 0}, 1.4380753, {-0.07, -0.12}, 0.0106708, 0.0137396, 0.00453326,
                         -0.00531531, -0.99483767, 0.006981317, 180, 4.5, 90));
  s.bodies.push_back(leg("fshin", 4, {-0.14, -0.24}, 1.2008368, {0.065, -0.09}, 0.00603053, 0.00822211,
                         0.00340505, 0.00324915, -1.2217305, 0.87266463, 120, 3, 60));
  s.bodies.push_back(leg("ffoot", 5, {0.13, -0.18}, 0.88451883, {0.045, -0.07}, 0.00270037, 0.00352911,
                         0.00170755, 0.00122866, -0.48869219, 0.48869219, 60, 1.5, 30));

  // Capsules: radius 0.046, centre and euler (0, beta, 0) in the body frame: axis (sin beta, cos beta).
  auto capsule = [](int body, P2 center, double beta_deg, double half_length) {
    CapsuleSpec c;
    c.body = body;
    c.center = center;
    c.axis = {std::sin(beta_deg * kDeg), std::cos(beta_deg * kDeg)};
    c.radius = 0.046;
    c.half_length = half_length;
    c.contype = c.conaffinity = 1;
    c.friction = 0.4;
    return c;
  };
  s.capsules.push_back(capsule(0, {0, 0}, 90, 0.5));  // fromto (-.5,0,0)-(.5,0,0)
  s.capsules.push_back(capsule(0, {0.6, 0.1}, 50, 0.15));
  s.capsules.push_back(capsule(1, {0.1, -0.13}, -218, 0.145));
  s.capsules.push_back(capsule(2, {-0.14, -0.07}, -116, 0.15));
  s.capsules.push_back(capsule(3, {0.03, -0.097}, -15, 0.094));
  s.capsules.push_back(capsule(4, {-0.07, -0.12}, 30, 0.133));
  s.capsules.push_back(capsule(5, {0.065, -0.09}, -34, 0.106));
  s.capsules.push_back(capsule(6, {0.045, -0.07}, -34, 0.07));
  s.floor_friction = 1.0;  // ground geom default friction; contact mu = max(0.4, 1) = 1
  s.floor_contype = s.floor_conaffinity = 1;
  // MuJoCo defaults: solref (0.02, 1), solimp (0.9, 0.95, 0.001, 0.5, 2) for contacts and limits.
  s.limit_soft = planar::SoftParams{};
  s.contact_soft = planar::SoftParams{};
  return s;
}

}  // namespace

const std::array<double, CheetahPhysics::kNumJoints> CheetahPhysics::kRangeLo = {
    -0.52359878, -0.87266463, -4.0142573, -0.99483767, -1.2217305, -0.48869219};
const std::array<double, CheetahPhysics::kNumJoints> CheetahPhysics::kRangeHi = {
    1.0471976, 0.87266463, 0.87266463, 0.006981317, 0.87266463, 0.48869219};

CheetahPhysics::CheetahPhysics() : model_(cheetah_spec()) {}

double cheetah_reward(double speed) {
  return tolerance(speed, 10.0, std::numeric_limits<double>::infinity(), 10.0, Sigmoid::Linear, 0.0);
}

void CheetahRun::initialize_episode(Rng& rng) {
  // dm_control: qpos0 (torso level at z 0.7), the 6 limited joints U(range) in model order, then 200
  // physics steps with zero control (the body drops and settles), then time = 0.
  std::array<double, CheetahPhysics::kNq> qpos{};
  for (int j = 0; j < CheetahPhysics::kNumJoints; ++j)
    qpos[3 + j] = rng.uniform(CheetahPhysics::kRangeLo[j], CheetahPhysics::kRangeHi[j]);
  physics_.set_qpos(qpos);
  const double zero[CheetahPhysics::kNumJoints] = {};
  for (int i = 0; i < 200; ++i) physics_.step(zero);
}

double CheetahRun::reward(double sensor_noise) const {
  return cheetah_reward(physics_.speed() + sensor_offset(sensor_noise));
}

void CheetahRun::state(double* out) const {
  for (int i = 1; i < CheetahPhysics::kNq; ++i) *out++ = physics_.qpos(i);
  for (int i = 0; i < CheetahPhysics::kNq; ++i) *out++ = physics_.qvel(i);
}

namespace {

render::Material solid(float r, float g, float b) {
  render::Material m;
  m.rgba = {r, g, b, 1.0f};
  return m;
}

}  // namespace

void CheetahRun::describe_scene(render::Scene& scene, render::Camera& camera) const {
  scene.geoms.clear();
  scene.geoms.push_back(
      render::Geom{render::Shape::Plane, {100, 0.8, 0.5}, {98, 0, 0}, render::kIdentity, planar::white_floor_grid()});
  planar::append_capsules(physics_.model(), solid(0.7f, 0.5f, 0.3f), scene.geoms);

  // trackcom: camera and light follow the whole-body COM with their qpos0 offsets (envs.md §1.5).
  const planar::P2 com = physics_.model().com();
  render::Light light;
  light.pos = {com.x - 0.03777, 0, com.z + 2.14897};
  light.dir = {0, 0, -1};
  scene.lights.assign(1, light);
  scene.skybox.mark_seed = 0xc4ee7a;

  // Camera 0 "side": quat (0.707, 0.707, 0, 0): looks along +y, image up +z. Near/far = 0.01/50 x extent 2.
  camera.pos = {com.x - 0.03777, -3.0, com.z + 0.14897};
  camera.rot = {1, 0, 0, 0, 0, -1, 0, 1, 0};
  camera.fovy_deg = 45.0;
  camera.znear = 0.02;
  camera.zfar = 100.0;
}

}  // namespace dn::envs
