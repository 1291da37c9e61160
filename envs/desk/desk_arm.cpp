#include "envs/desk/desk_arm.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace dn::envs::desk {
namespace {

struct Quat {
  double w, x, y, z;
};

Quat quat_mul(const Quat& a, const Quat& b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

// MuJoCo's default euler sequence "xyz" (intrinsic): q = qx(a) qy(b) qz(c).
Quat euler_xyz(double a, double b, double c) {
  const Quat qx{std::cos(a / 2), std::sin(a / 2), 0, 0};
  const Quat qy{std::cos(b / 2), 0, std::sin(b / 2), 0};
  const Quat qz{std::cos(c / 2), 0, 0, std::sin(c / 2)};
  return quat_mul(quat_mul(qx, qy), qz);
}

Mat3 quat_to_mat(Quat q) {
  const double n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  q = {q.w / n, q.x / n, q.y / n, q.z / n};
  const double w = q.w, x = q.x, y = q.y, z = q.z;
  return {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
          2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
          2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
}

Mat3 mat_mul(const Mat3& a, const Mat3& b) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
  return r;
}

Vec3 mat_vec(const Mat3& a, const Vec3& v) {
  return {a[0] * v[0] + a[1] * v[1] + a[2] * v[2], a[3] * v[0] + a[4] * v[1] + a[5] * v[2],
          a[6] * v[0] + a[7] * v[1] + a[8] * v[2]};
}

Vec3 add(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double norm(const Vec3& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

Mat3 rot_z(double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  return {c, -s, 0, s, c, 0, 0, 0, 1};
}

// The kinematic tree (franka_panda.xml): parent index (-1 = base), position and orientation in the parent.
struct BodySpec {
  int parent;
  Vec3 pos;
  Quat quat;
  double mass;
  Vec3 com;
  std::array<double, 6> inertia;  // Ixx, Iyy, Izz, Ixy, Ixz, Iyz about the COM, body frame
};

const std::array<BodySpec, Panda::kBodies>& body_specs() {
  static const std::array<BodySpec, Panda::kBodies> specs = {{
      {-1, {0, 0, 0.333}, {1, 0, 0, 0}, 2.70630, {1.1e-05, -0.03127, -0.06937},
       {0.0160285, 0.0138828, 0.00647658, 3.9e-07, 1.04e-06, 0.0031287}},
      {0, {0, 0, 0}, {0.707107, -0.707107, 0, 0}, 2.73046, {-1.3e-05, -0.07032, 0.03118},
       {0.0163724, 0.00653901, 0.0142075, -1.85e-06, -6.4e-07, -0.00317719}},
      {1, {0, -0.316, 0}, {0.707107, 0.707107, 0, 0}, 2.04104, {0.04435, 0.02493, -0.03813},
       {0.00649323, 0.00783323, 0.00656373, -0.00126429, -0.00216029, -0.00116718}},
      {2, {0.0825, 0, 0}, {0.707107, 0.707107, 0, 0}, 2.08129, {-0.03855, 0.03953, 0.02472},
       {0.00677046, 0.00670113, 0.00814043, 0.00224533, -0.00128868, 0.00121395}},
      {3, {-0.0825, 0.384, 0}, {0.707107, -0.707107, 0, 0}, 3.00049, {-6.4e-05, 0.03841, -0.10997},
       {0.0261857, 0.0238065, 0.00678393, -8.1e-06, -3.49e-05, -0.00514785}},
      {4, {0, 0, 0}, euler_xyz(1.57, 0, 1.57), 1.32350, {0.05100, 0.00693, 0.00617},
       {0.0021383, 0.00326553, 0.0039789, -0.000150371, 0.000271447, 2.69e-05}},
      {5, {0.088, 0, 0}, euler_xyz(1.57, 0, 0.7854), 1.01909, {0.00168, 0.00168, 0.12076},
       {0.00231296, 0.00231381, 0.00285778, -0.00118844, 4.79e-05, 4.77e-05}},
      {6, {0, 0, 0.1654}, {0.92388, 0, 0, -0.382683}, 0.0927059, {-1.6e-05, 0.011873, 0.043410},
       {6.09611e-05, 6.52863e-05, 1.14203e-05, -1.0e-08, 2.81e-08, 4.81513e-06}},
      {6, {0, 0, 0.1654}, {0.92388, 0, 0, -0.382683}, 0.0927059, {1.6e-05, -0.011873, 0.043410},
       {6.09611e-05, 6.52863e-05, 1.14203e-05, -1.0e-08, -2.81e-08, -4.81513e-06}},
  }};
  return specs;
}

const std::array<Mat3, Panda::kBodies>& body_rotations() {
  static const std::array<Mat3, Panda::kBodies> r = [] {
    std::array<Mat3, Panda::kBodies> out{};
    for (int i = 0; i < Panda::kBodies; ++i) out[i] = quat_to_mat(body_specs()[i].quat);
    return out;
  }();
  return r;
}

constexpr Vec3 kSite{0, 0, 0.210};  // end_effector site on link7
constexpr int kLink7 = 6;

// Capsule/cylinder orientations: local z along the body's x or y axis.
constexpr Mat3 kAlongX = {0, 0, 1, 0, 1, 0, -1, 0, 0};
constexpr Mat3 kAlongY = {1, 0, 0, 0, 0, 1, 0, -1, 0};
constexpr Mat3 kId = render::kIdentity;

void solve3(const double a_in[9], const double b_in[3], double x[3]) {
  // Gaussian elimination with partial pivoting on a 3x3 system.
  double a[3][4];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) a[i][j] = a_in[i * 3 + j];
    a[i][3] = b_in[i];
  }
  for (int c = 0; c < 3; ++c) {
    int p = c;
    for (int r = c + 1; r < 3; ++r)
      if (std::abs(a[r][c]) > std::abs(a[p][c])) p = r;
    for (int j = 0; j < 4; ++j) std::swap(a[c][j], a[p][j]);
    const double d = a[c][c];
    if (std::abs(d) < 1e-300) {
      x[0] = x[1] = x[2] = 0;
      return;
    }
    for (int r = c + 1; r < 3; ++r) {
      const double f = a[r][c] / d;
      for (int j = c; j < 4; ++j) a[r][j] -= f * a[c][j];
    }
  }
  for (int i = 2; i >= 0; --i) {
    double s = a[i][3];
    for (int j = i + 1; j < 3; ++j) s -= a[i][j] * x[j];
    x[i] = s / a[i][i];
  }
}

// Solve (J^T J + lambda I) dq = J^T err for a 3x6 J; for lambda = 0 the minimum-norm least-squares
// solution dq = J^T (J J^T)^-1 err (numpy's lstsq), computed through the 3x3 system. The identity
// (J^T J + l I)^-1 J^T = J^T (J J^T + l I)^-1 makes one 3x3 solve serve both cases.
void damped_step(const double* jac, const Vec3& err, double lambda, double* dq) {
  double jjt[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int k = 0; k < Panda::kIkJoints; ++k) s += jac[i * 6 + k] * jac[j * 6 + k];
      jjt[i * 3 + j] = s + (i == j ? lambda : 0.0);
    }
  double y[3];
  solve3(jjt, err.data(), y);
  for (int k = 0; k < Panda::kIkJoints; ++k) dq[k] = jac[k] * y[0] + jac[6 + k] * y[1] + jac[12 + k] * y[2];
}

void set_body_pose(dBodyID body, const Frame& frame, const Vec3& com) {
  const Vec3 p = add(frame.pos, mat_vec(frame.rot, com));
  dMatrix3 r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r[i * 4 + j] = frame.rot[i * 3 + j];
    r[i * 4 + 3] = 0;
  }
  dBodySetPosition(body, p[0], p[1], p[2]);
  dBodySetRotation(body, r);
  dBodySetLinearVel(body, 0, 0, 0);
  dBodySetAngularVel(body, 0, 0, 0);
}

}  // namespace

const std::array<double, Panda::kJoints> Panda::kJointLow = {-2.8973, -1.7628, -2.8973, -3.0718, -2.8973,
                                                             -1.6573, -2.8973, 0.0,     0.0};
const std::array<double, Panda::kJoints> Panda::kJointHigh = {2.8973, 1.7628, 2.8973, -0.4, 2.8973,
                                                              2.1127, 2.8973, 0.04,   0.04};
const std::array<double, Panda::kJoints> Panda::kCtrlLow = {-2.9671, -1.8326, -2.9671, -3.1416, -2.9671,
                                                            -3.7525, -2.9671, 0.0,     0.0};
const std::array<double, Panda::kJoints> Panda::kCtrlHigh = {2.9671, 1.8326, 2.9671, 0.0, 2.9671,
                                                             2.1817, 2.9671, 0.04,   0.04};
const std::array<double, Panda::kJoints> Panda::kKp = {870, 870, 870, 870, 120, 120, 120, 500, 500};
const std::array<double, Panda::kJoints> Panda::kForceLimit = {87, 87, 87, 87, 12, 12, 12, 70, 70};
const std::array<double, Panda::kJoints> Panda::kDamping = {100, 100, 100, 100, 10, 10, 10, 100, 100};
const std::array<double, Panda::kJoints> Panda::kInitPose = {-0.30, -0.4, 0.28, -2.5, 0.13, 1.87, 0.91, 0.01, 0.01};

Frame Panda::base() { return Frame{quat_to_mat(euler_xyz(0, 0, 1.57)), {0, 0.1, 0.55}}; }

void Panda::forward(const double* q, std::array<Frame, kBodies>& bodies, Vec3& end_effector) {
  const Frame root = base();
  const auto& specs = body_specs();
  const auto& rots = body_rotations();
  for (int i = 0; i < kBodies; ++i) {
    const BodySpec& s = specs[i];
    const Frame& parent = s.parent < 0 ? root : bodies[s.parent];
    Frame f;
    f.pos = add(parent.pos, mat_vec(parent.rot, s.pos));
    f.rot = mat_mul(parent.rot, rots[i]);
    if (i < kArmJoints) {
      f.rot = mat_mul(f.rot, rot_z(q[i]));
    } else {
      // Finger slides along +y (left) or -y (right) of its frame.
      const double side = i == kArmJoints ? 1.0 : -1.0;
      f.pos = add(f.pos, mat_vec(f.rot, Vec3{0, side * q[i], 0}));
    }
    bodies[i] = f;
  }
  end_effector = add(bodies[kLink7].pos, mat_vec(bodies[kLink7].rot, kSite));
}

Vec3 Panda::end_effector(const double* q) {
  std::array<Frame, kBodies> b;
  Vec3 ee;
  forward(q, b, ee);
  return ee;
}

void Panda::jacobian(const double* q, double* jac) {
  std::array<Frame, kBodies> b;
  Vec3 ee;
  forward(q, b, ee);
  for (int k = 0; k < kIkJoints; ++k) {
    const Vec3 axis{b[k].rot[2], b[k].rot[5], b[k].rot[8]};
    const Vec3 col = cross(axis, sub(ee, b[k].pos));
    for (int i = 0; i < 3; ++i) jac[i * 6 + k] = col[i];
  }
}

double Panda::solve_ik(double* q, const Vec3& target) {
  // dm_control.utils.inverse_kinematics.qpos_from_site_pose with RoboDesk's arguments.
  constexpr double kTol = 1e-14, kRegThreshold = 0.1, kRegStrength = 3e-2, kMaxUpdateNorm = 2.0,
                   kProgressThresh = 20.0;
  constexpr int kMaxSteps = 100;
  double err_norm = 0;
  for (int step = 0; step < kMaxSteps; ++step) {
    const Vec3 err = sub(target, end_effector(q));
    err_norm = norm(err);
    if (err_norm < kTol) break;
    double jac[18], dq[kIkJoints];
    jacobian(q, jac);
    damped_step(jac, err, err_norm > kRegThreshold ? kRegStrength : 0.0, dq);
    double update_norm = 0;
    for (double d : dq) update_norm += d * d;
    update_norm = std::sqrt(update_norm);
    if (update_norm == 0 || err_norm / update_norm > kProgressThresh) break;
    if (update_norm > kMaxUpdateNorm)
      for (double& d : dq) d *= kMaxUpdateNorm / update_norm;
    for (int k = 0; k < kIkJoints; ++k) q[k] += dq[k];
  }
  return norm(sub(target, end_effector(q)));
}

std::array<double, Panda::kJoints> Panda::targets_from_action(const double* q, const Vec3& ee, const double* action) {
  std::array<double, kJoints> j;
  std::copy(q, q + kJoints, j.begin());
  const Vec3 target{ee[0] + kEndEffectorScale * action[0], ee[1] + kEndEffectorScale * action[1],
                    ee[2] + kEndEffectorScale * action[2]};
  solve_ik(j.data(), target);
  // RoboDesk maps a3 from [-1, 1] to the wrist's control range (+-2.9671) and moves 2% of it.
  j[6] = std::clamp(q[6] + kWristScale * (action[3] * kCtrlHigh[6]), kCtrlLow[6], kCtrlHigh[6]);
  j[7] = j[8] = (action[4] + 1) * 0.5 * (kCtrlHigh[7] - kCtrlLow[7]) + kCtrlLow[7];
  for (int i = 0; i < kJoints; ++i) j[i] = std::clamp(j[i], kCtrlLow[i], kCtrlHigh[i]);
  return j;
}

const std::vector<PandaGeom>& panda_geoms() {
  using render::Shape;
  const Mat3 hand = quat_to_mat({0.92388, 0, 0, -0.382683});
  static const std::vector<PandaGeom> geoms = {
      {-1, Shape::Cylinder, {0.06, 0.07, 0}, {0, 0, 0.07}, kId, false},
      {0, Shape::Capsule, {0.06, 0.06, 0}, {0, 0, -0.1}, kId, false},
      {1, Shape::Cylinder, {0.06, 0.06, 0}, {0, 0, 0}, kId, false},
      {1, Shape::Capsule, {0.06, 0.09, 0}, {0, -0.12, 0}, kAlongY, false},
      {2, Shape::Capsule, {0.055, 0.04, 0}, {0, 0, -0.06}, kId, false},
      {2, Shape::Capsule, {0.055, 0.0412, 0}, {0.0412, 0, 0}, kAlongX, false},
      {3, Shape::Capsule, {0.055, 0.0412, 0}, {-0.0412, 0, 0}, kAlongX, false},
      {3, Shape::Capsule, {0.055, 0.05, 0}, {-0.0825, 0.07, 0}, kAlongY, false},
      {4, Shape::Capsule, {0.05, 0.12, 0}, {0, 0, -0.2}, kId, false},
      {5, Shape::Cylinder, {0.05, 0.04, 0}, {0, 0, 0}, kId, false},
      {5, Shape::Capsule, {0.05, 0.044, 0}, {0.044, 0, 0}, kAlongX, false},
      {6, Shape::Cylinder, {0.045, 0.05, 0}, {0, 0, 0.055}, kId, false},
      {6, Shape::Box, {0.025, 0.1, 0.03}, {0, 0, 0.137}, hand, true},
      {7, Shape::Box, {0.0185, 0.012, 0.0175}, {0, 0.014, 0.015}, kId, true},
      {7, Shape::Box, {0.01, 0.008, 0.03}, {0, 0.012, 0.062}, kId, true},
      {8, Shape::Box, {0.0185, 0.012, 0.0175}, {0, -0.014, 0.015}, kId, true},
      {8, Shape::Box, {0.01, 0.008, 0.03}, {0, -0.012, 0.062}, kId, true},
  };
  return geoms;
}

PandaArm::PandaArm(dWorldID world, dSpaceID space, void* tag) {
  const auto& specs = body_specs();
  std::array<double, Panda::kJoints> zero{};
  std::array<Frame, Panda::kBodies> frames;
  Vec3 ee;
  Panda::forward(zero.data(), frames, ee);
  for (int i = 0; i < Panda::kBodies; ++i) {
    const BodySpec& s = specs[i];
    bodies_[i] = dBodyCreate(world);
    com_[i] = s.com;
    dMass m;
    dMassSetParameters(&m, s.mass, 0, 0, 0, s.inertia[0], s.inertia[1], s.inertia[2], s.inertia[3], s.inertia[4],
                       s.inertia[5]);
    dBodySetMass(bodies_[i], &m);
    dBodySetGravityMode(bodies_[i], 0);
    set_body_pose(bodies_[i], frames[i], com_[i]);
  }
  // Joints are created at q = 0: ODE measures hinge angles and slider positions from here.
  for (int i = 0; i < Panda::kArmJoints; ++i) {
    const Frame& f = frames[i];
    const int parent = specs[i].parent;
    hinges_[i].create(world, bodies_[i], parent < 0 ? nullptr : bodies_[parent], f.pos, {f.rot[2], f.rot[5], f.rot[8]},
                      Panda::kDamping[i]);
    hinges_[i].set_limits(Panda::kJointLow[i], Panda::kJointHigh[i], 0.2, 1e-6);
  }
  for (int k = 0; k < 2; ++k) {
    const int i = Panda::kArmJoints + k;
    const Frame& f = frames[i];
    const double side = k == 0 ? 1.0 : -1.0;
    const Vec3 axis{side * f.rot[1], side * f.rot[4], side * f.rot[7]};
    sliders_[k] = dJointCreateSlider(world, nullptr);
    dJointAttach(sliders_[k], bodies_[i], bodies_[kLink7]);
    dJointSetSliderAxis(sliders_[k], axis[0], axis[1], axis[2]);
    dJointSetSliderParam(sliders_[k], dParamLoStop, Panda::kJointLow[i]);
    dJointSetSliderParam(sliders_[k], dParamHiStop, Panda::kJointHigh[i]);
    dJointSetSliderParam(sliders_[k], dParamStopERP, 0.2);
    dJointSetSliderParam(sliders_[k], dParamStopCFM, 1e-6);
    finger_motors_[k] = dJointCreateLMotor(world, nullptr);
    dJointAttach(finger_motors_[k], bodies_[i], bodies_[kLink7]);
    dJointSetLMotorNumAxes(finger_motors_[k], 1);
    dJointSetLMotorAxis(finger_motors_[k], 0, 1, axis[0], axis[1], axis[2]);
    dJointSetLMotorParam(finger_motors_[k], dParamVel, 0.0);
    dJointSetLMotorParam(finger_motors_[k], dParamFMax, dInfinity);
    dJointSetLMotorParam(finger_motors_[k], dParamCFM, 1.0 / Panda::kDamping[i]);
  }
  for (const PandaGeom& g : panda_geoms()) {
    if (!g.collides) continue;
    dGeomID geom = nullptr;
    if (g.shape != render::Shape::Box) fail(DN_EINTERNAL, "PandaArm: colliding robot geoms must be boxes");
    geom = dCreateBox(space, 2 * g.size[0], 2 * g.size[1], 2 * g.size[2]);
    dGeomSetBody(geom, bodies_[g.body]);
    const Vec3 off = sub(g.pos, com_[g.body]);
    dGeomSetOffsetPosition(geom, off[0], off[1], off[2]);
    dMatrix3 r;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) r[a * 4 + b] = g.rot[a * 3 + b];
      r[a * 4 + 3] = 0;
    }
    dGeomSetOffsetRotation(geom, r);
    dGeomSetData(geom, tag);
  }
  set_configuration(Panda::kInitPose.data());
}

void PandaArm::set_configuration(const double* q_in) {
  std::array<double, Panda::kJoints> q;
  for (int i = 0; i < Panda::kJoints; ++i) q[i] = std::clamp(q_in[i], Panda::kJointLow[i], Panda::kJointHigh[i]);
  std::array<Frame, Panda::kBodies> frames;
  Vec3 ee;
  Panda::forward(q.data(), frames, ee);
  for (int i = 0; i < Panda::kBodies; ++i) set_body_pose(bodies_[i], frames[i], com_[i]);
  for (int i = 0; i < Panda::kArmJoints; ++i) hinges_[i].reset_angle(q[i]);
  q_ = q;
  q_[7] = dJointGetSliderPosition(sliders_[0]);
  q_[8] = dJointGetSliderPosition(sliders_[1]);
}

void PandaArm::apply_servos(const std::array<double, Panda::kJoints>& ctrl) {
  for (int i = 0; i < Panda::kJoints; ++i) {
    const double c = std::clamp(ctrl[i], Panda::kCtrlLow[i], Panda::kCtrlHigh[i]);
    const double torque = std::clamp(Panda::kKp[i] * (c - q_[i]), -Panda::kForceLimit[i], Panda::kForceLimit[i]);
    const double vel = torque / Panda::kDamping[i];
    if (i < Panda::kArmJoints)
      dJointSetAMotorParam(hinges_[i].damper, dParamVel, vel);
    else
      dJointSetLMotorParam(finger_motors_[i - Panda::kArmJoints], dParamVel, vel);
  }
}

void PandaArm::sync() {
  for (int i = 0; i < Panda::kArmJoints; ++i) {
    hinges_[i].sync_angle();
    q_[i] = hinges_[i].angle_unwrapped;
  }
  q_[7] = dJointGetSliderPosition(sliders_[0]);
  q_[8] = dJointGetSliderPosition(sliders_[1]);
}

std::array<double, Panda::kJoints> PandaArm::qvel() const {
  std::array<double, Panda::kJoints> v;
  for (int i = 0; i < Panda::kArmJoints; ++i) v[i] = hinges_[i].rate();
  v[7] = dJointGetSliderPositionRate(sliders_[0]);
  v[8] = dJointGetSliderPositionRate(sliders_[1]);
  return v;
}

Frame PandaArm::body_frame(int i) const {
  const dReal* p = dBodyGetPosition(bodies_[i]);
  const dReal* r = dBodyGetRotation(bodies_[i]);
  Frame f;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) f.rot[a * 3 + b] = r[a * 4 + b];
  f.pos = sub(Vec3{p[0], p[1], p[2]}, mat_vec(f.rot, com_[i]));
  return f;
}

Vec3 PandaArm::end_effector() const {
  const Frame f = body_frame(kLink7);
  return add(f.pos, mat_vec(f.rot, kSite));
}

bool PandaArm::is_robot_body(dBodyID b) const {
  return b && std::find(bodies_.begin(), bodies_.end(), b) != bodies_.end();
}

void PandaArm::describe(std::vector<render::Geom>& geoms, const render::Material& material) const {
  std::array<Frame, Panda::kBodies> frames;
  for (int i = 0; i < Panda::kBodies; ++i) frames[i] = body_frame(i);
  const Frame root = Panda::base();
  for (const PandaGeom& g : panda_geoms()) {
    const Frame& f = g.body < 0 ? root : frames[g.body];
    geoms.push_back(render::Geom{g.shape, g.size, add(f.pos, mat_vec(f.rot, g.pos)), mat_mul(f.rot, g.rot), material});
  }
}

}  // namespace dn::envs::desk
