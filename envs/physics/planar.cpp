#include "envs/physics/planar.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <cstdio>
#include <cstdlib>

#include <Eigen/Cholesky>

#include "core/error.h"

namespace dn::envs::planar {
namespace {

// MuJoCo (x, y, z) -> ODE (x, z, -y) and back.
inline void to_ode(double x, double y, double z, double out[3]) {
  out[0] = x;
  out[1] = z;
  out[2] = -y;
}
inline std::array<double, 3> from_ode(const double* v) { return {v[0], -v[2], v[1]}; }

// MuJoCo's pitch about +y is a rotation by -pitch about ODE's Z.
void set_ode_pitch(dBodyID body, double pitch) {
  dQuaternion q = {std::cos(-pitch / 2), 0, 0, std::sin(-pitch / 2)};
  dBodySetQuaternion(body, q);
}

// p rotated by R_y(pitch): (c x + s z, -s x + c z).
inline P2 rotate(double pitch, P2 p) {
  const double c = std::cos(pitch), s = std::sin(pitch);
  return {c * p.x + s * p.z, -s * p.x + c * p.z};
}

// Solves A x = b for a small symmetric positive definite A (row-major n x n; the mass matrix, up to 9 x 9).
std::vector<double> solve_spd(const std::vector<double>& a, const std::vector<double>& b) {
  const Eigen::Index n = static_cast<Eigen::Index>(b.size());
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::VectorXd x = Eigen::Map<const RowMajor>(a.data(), n, n).ldlt().solve(Eigen::Map<const Eigen::VectorXd>(b.data(), n));
  return {x.data(), x.data() + n};
}

double ode_pitch(dBodyID body) {
  const dReal* r = dBodyGetRotation(body);  // row-major 3x4; rotation about Z by phi = -pitch
  return -std::atan2(r[4], r[0]);
}

// MuJoCo's reference-acceleration stiffness and damping for solref (engine_core_constraint.c).
void solref_kb(const SoftParams& p, double& k, double& b) {
  k = 1.0 / (p.dmax * p.dmax * p.timeconst * p.timeconst * p.dampratio * p.dampratio);
  b = 2.0 / (p.dmax * p.timeconst);
}

}  // namespace

double impedance(const SoftParams& p, double violation) {
  double d;
  const double x = std::abs(violation) / p.width;
  if (p.width <= 0 || x >= 1) {
    d = p.dmax;
  } else if (p.dmin == p.dmax) {
    d = p.dmin;
  } else {
    double y;
    if (p.power == 1) {
      y = x;
    } else if (x <= p.midpoint) {
      y = p.power == 2 ? x * x / p.midpoint : std::pow(x, p.power) / std::pow(p.midpoint, p.power - 1);
    } else {
      y = p.power == 2 ? 1 - (1 - x) * (1 - x) / (1 - p.midpoint)
                       : 1 - std::pow(1 - x, p.power) / std::pow(1 - p.midpoint, p.power - 1);
    }
    d = p.dmin + y * (p.dmax - p.dmin);
  }
  return std::clamp(d, 1e-4, 0.9999);
}

PlanarModel::PlanarModel(const ModelSpec& spec) : spec_(spec) {
  const dWorldID w = world_.id();
  dWorldSetGravity(w, 0, -9.81, 0);  // MuJoCo -z is ODE -Y
  // The joints are exact in MuJoCo's generalized coordinates: keep ODE's joint rows hard.
  dWorldSetCFM(w, 1e-10);
  contacts_ = dJointGroupCreate(0);
  const int nb = num_bodies();
  if (nb < 1 || spec_.bodies[0].parent != -1) fail(DN_EINTERNAL, "planar model: body 0 must be the root");

  // Body origins at qpos0 (all body frames are unrotated there).
  origin0_.resize(nb);
  for (int b = 0; b < nb; ++b) {
    const auto& s = spec_.bodies[b];
    if (b > 0 && (s.parent < 0 || s.parent >= b)) fail(DN_EINTERNAL, "planar model: parents must come first");
    origin0_[b] = b == 0 ? s.pos : P2{origin0_[s.parent].x + s.pos.x, origin0_[s.parent].z + s.pos.z};
  }

  bodies_.resize(nb);
  for (int b = 0; b < nb; ++b) {
    const auto& s = spec_.bodies[b];
    bodies_[b] = dBodyCreate(w);
    // Inertia tensor mapped into ODE axes: I_ode = P I P^T with P: (x, y, z) -> (x, z, -y).
    // MuJoCo (xx, yy, zz, xz) -> ODE (XX = xx, YY = zz, ZZ = yy, XY = xz).
    dMass m;
    dMassSetParameters(&m, s.mass, 0, 0, 0, s.ixx, s.izz, s.iyy, s.ixz, 0, 0);
    dBodySetMass(bodies_[b], &m);
    dBodySetGyroscopicMode(bodies_[b], 1);
    double p[3];
    to_ode(origin0_[b].x + s.com.x, 0, origin0_[b].z + s.com.z, p);
    dBodySetPosition(bodies_[b], p[0], p[1], p[2]);
  }


  joints_.resize(nb - 1);
  for (int b = 1; b < nb; ++b) {
    const auto& s = spec_.bodies[b];
    Joint& j = joints_[b - 1];
    double anchor[3], axis[3];
    to_ode(origin0_[b].x + s.anchor.x, 0, origin0_[b].z + s.anchor.z, anchor);
    to_ode(0, s.axis_sign, 0, axis);
    // A ball joint holds the anchor (in-plane rows X, Y and an idle Z row); nothing in the model acts
    // out of the plane (in-plane forces and contact normals, torques about ODE Z, inertia products
    // with the plane normal zero), so the hinge's two extra rotation rows and a planar joint on the root
    // would only enlarge ODE's LCP. Each step re-places the bodies in the plane (see step()).
    j.axis_z = axis[2];
    j.hinge = dJointCreateBall(w, nullptr);
    dJointAttach(j.hinge, bodies_[b], bodies_[s.parent]);
    dJointSetBallAnchor(j.hinge, anchor[0], anchor[1], anchor[2]);
    j.motor = dJointCreateAMotor(w, nullptr);
    dJointAttach(j.motor, bodies_[b], bodies_[s.parent]);
    dJointSetAMotorMode(j.motor, dAMotorUser);
    dJointSetAMotorNumAxes(j.motor, 2);
    dJointSetAMotorAxis(j.motor, 0, 1, axis[0], axis[1], axis[2]);
    dJointSetAMotorAxis(j.motor, 1, 1, axis[0], axis[1], axis[2]);
    // Armature as rotor inertia: tau = -(a/h) (qdot' - qdot), solved with the constraints (MuJoCo's M
    // includes armature in the constraint solve). No armature: no row.
    dJointSetAMotorParam(j.motor, dParamFMax, s.armature > 0 ? dInfinity : 0.0);
    if (s.armature > 0) dJointSetAMotorParam(j.motor, dParamCFM, spec_.timestep / s.armature);
    dJointSetAMotorParam(j.motor, dParamFMax2, 0.0);
    dJointSetAMotorParam(j.motor, dParamLoStop2, s.range_lo);
    dJointSetAMotorParam(j.motor, dParamHiStop2, s.range_hi);
    dJointSetAMotorParam(j.motor, dParamLoStop2, s.range_lo);
  }

  geoms_.resize(spec_.capsules.size());
  for (size_t c = 0; c < spec_.capsules.size(); ++c) {
    const auto& s = spec_.capsules[c];
    const auto& bs = spec_.bodies[s.body];
    geoms_[c] = dCreateCapsule(nullptr, s.radius, 2 * s.half_length);
    dGeomSetBody(geoms_[c], bodies_[s.body]);
    double off[3], ax[3];
    to_ode(s.center.x - bs.com.x, 0, s.center.z - bs.com.z, off);
    to_ode(s.axis.x, 0, s.axis.z, ax);
    dGeomSetOffsetPosition(geoms_[c], off[0], off[1], off[2]);
    dMatrix3 r;
    dRFromZAxis(r, ax[0], ax[1], ax[2]);
    dGeomSetOffsetRotation(geoms_[c], r);
  }
  floor_ = dCreatePlane(nullptr, 0, 1, 0, 0);

  // MuJoCo's filter: (contype1 & conaffinity2) || (contype2 & conaffinity1), never within one body or
  // between a parent and its child.
  auto compatible = [](unsigned t1, unsigned a1, unsigned t2, unsigned a2) { return (t1 & a2) || (t2 & a1); };
  for (size_t c = 0; c < spec_.capsules.size(); ++c) {
    const auto& s = spec_.capsules[c];
    if (compatible(s.contype, s.conaffinity, spec_.floor_contype, spec_.floor_conaffinity))
      pairs_.emplace_back(static_cast<int>(c), -1);
  }
  for (size_t c1 = 0; c1 < spec_.capsules.size(); ++c1) {
    for (size_t c2 = c1 + 1; c2 < spec_.capsules.size(); ++c2) {
      const auto& s1 = spec_.capsules[c1];
      const auto& s2 = spec_.capsules[c2];
      if (s1.body == s2.body) continue;
      if (spec_.bodies[s1.body].parent == s2.body || spec_.bodies[s2.body].parent == s1.body) continue;
      if (compatible(s1.contype, s1.conaffinity, s2.contype, s2.conaffinity))
        pairs_.emplace_back(static_cast<int>(c1), static_cast<int>(c2));
    }
  }
  compute_invweight0();
  const std::vector<double> zero(3 + num_joints(), 0.0);
  set_qpos(zero.data());
}

// MuJoCo's body_invweight0 and dof_invweight0 (engine_setconst.c): at qpos0, the mean diagonal of
// J M^-1 J^T for each body's COM translation and rotation Jacobians (over all 3 world axes, so the
// y row of these planar models counts as 0), and diag(M^-1) for each dof. MuJoCo scales its soft
// constraints' R with these (efc_diagApprox). M is built from finite-difference COM Jacobians.
void PlanarModel::compute_invweight0() {
  const int nb = num_bodies(), n = 3 + num_joints();
  std::vector<double> q0(n, 0.0), J, M;
  jacobian(q0.data(), J);
  mass_matrix(J, M);
  // Invert M (symmetric positive definite) by Gauss-Jordan.
  std::vector<double> inv(static_cast<size_t>(n) * n, 0.0);
  for (int i = 0; i < n; ++i) inv[i * n + i] = 1;
  for (int c = 0; c < n; ++c) {
    const double piv = M[c * n + c];
    for (int j = 0; j < n; ++j) M[c * n + j] /= piv, inv[c * n + j] /= piv;
    for (int r = 0; r < n; ++r) {
      if (r == c) continue;
      const double f = M[r * n + c];
      for (int j = 0; j < n; ++j) M[r * n + j] -= f * M[c * n + j], inv[r * n + j] -= f * inv[c * n + j];
    }
  }
  auto quad = [&](int b, int k) {
    double s = 0;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) s += J[(3 * b + k) * n + i] * inv[i * n + j] * J[(3 * b + k) * n + j];
    return s;
  };
  body_invweight_tran_.resize(nb);
  body_invweight_rot_.resize(nb);
  for (int b = 0; b < nb; ++b) {
    body_invweight_tran_[b] = (quad(b, 0) + quad(b, 1)) / 3;
    body_invweight_rot_[b] = quad(b, 2) / 3;
  }
  for (int j = 0; j < num_joints(); ++j) joints_[j].limit_inv_mass = inv[(3 + j) * n + 3 + j];
}

void PlanarModel::kinematics(const double* q, std::vector<P2>& origin, std::vector<double>& pitch,
                             std::vector<P2>& com, std::vector<P2>& anchor) const {
  const int nb = num_bodies();
  origin.resize(nb), pitch.resize(nb), com.resize(nb), anchor.resize(nb);
  pitch[0] = q[2];
  origin[0] = {origin0_[0].x + q[0], origin0_[0].z + q[1]};
  anchor[0] = origin[0];
  // cos and sin of each body's pitch, computed once (this runs twice a physics step).
  std::vector<double> cs(2 * nb);
  auto rot = [&](int b, P2 p) {
    const double c = cs[2 * b], s = cs[2 * b + 1];
    return P2{c * p.x + s * p.z, -s * p.x + c * p.z};  // = rotate(pitch[b], p)
  };
  cs[0] = std::cos(pitch[0]), cs[1] = std::sin(pitch[0]);
  for (int b = 1; b < nb; ++b) {
    const auto& s = spec_.bodies[b];
    const int p = s.parent;
    pitch[b] = pitch[p] + s.axis_sign * q[2 + b];
    cs[2 * b] = std::cos(pitch[b]), cs[2 * b + 1] = std::sin(pitch[b]);
    // The anchor stays where it is in the parent's frame; the body turns about it.
    const P2 a = rot(p, P2{s.pos.x + s.anchor.x, s.pos.z + s.anchor.z});
    anchor[b] = {origin[p].x + a.x, origin[p].z + a.z};
    const P2 a_child = rot(b, s.anchor);
    origin[b] = {anchor[b].x - a_child.x, anchor[b].z - a_child.z};
  }
  for (int b = 0; b < nb; ++b) {
    const P2 c = rot(b, spec_.bodies[b].com);
    com[b] = {origin[b].x + c.x, origin[b].z + c.z};
  }
}

void PlanarModel::jacobian(const double* q, std::vector<double>& J) const {
  std::vector<P2> origin, com, anchor;
  std::vector<double> pitch;
  kinematics(q, origin, pitch, com, anchor);
  jacobian(origin, com, anchor, J);
}

void PlanarModel::jacobian(const std::vector<P2>& origin, const std::vector<P2>& com, const std::vector<P2>& anchor,
                           std::vector<double>& J) const {
  const int nb = num_bodies(), n = 3 + num_joints();
  J.assign(static_cast<size_t>(3 * nb) * n, 0.0);
  for (int b = 0; b < nb; ++b) {
    double* jx = &J[(3 * b) * n];
    double* jz = &J[(3 * b + 1) * n];
    double* jp = &J[(3 * b + 2) * n];
    jx[0] = 1, jz[1] = 1;
    // A rotation d(theta) about +y at point p moves c by d(theta) (c_z - p_z, -(c_x - p_x)).
    jx[2] = com[b].z - origin[0].z, jz[2] = -(com[b].x - origin[0].x), jp[2] = 1;
    for (int a = b; a > 0; a = spec_.bodies[a].parent) {
      const double s = spec_.bodies[a].axis_sign;
      jx[2 + a] = s * (com[b].z - anchor[a].z);
      jz[2 + a] = -s * (com[b].x - anchor[a].x);
      jp[2 + a] = s;
    }
  }
}

void PlanarModel::mass_matrix(const std::vector<double>& J, std::vector<double>& M) const {
  const int nb = num_bodies(), n = 3 + num_joints();
  M.assign(static_cast<size_t>(n) * n, 0.0);
  for (int b = 0; b < nb; ++b) {
    const auto& s = spec_.bodies[b];
    const double* jx = &J[(3 * b) * n];
    const double* jz = &J[(3 * b + 1) * n];
    const double* jp = &J[(3 * b + 2) * n];
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) M[i * n + j] += s.mass * (jx[i] * jx[j] + jz[i] * jz[j]) + s.iyy * jp[i] * jp[j];
  }
  for (int j = 0; j < num_joints(); ++j) M[(3 + j) * n + 3 + j] += spec_.bodies[j + 1].armature;
}

void PlanarModel::place(const double* q, const double* v) {
  const int nb = num_bodies(), n = 3 + num_joints();
  // Kept for the next step(), which starts from this configuration.
  std::vector<P2>& origin = kin_origin_;
  std::vector<P2>& com = kin_com_;
  std::vector<P2>& anchor = kin_anchor_;
  std::vector<double>& pitch = kin_pitch_;
  std::vector<double>& J = kin_J_;
  kinematics(q, origin, pitch, com, anchor);
  jacobian(origin, com, anchor, J);
  for (int b = 0; b < nb; ++b) {
    double vx = 0, vz = 0, w = 0;
    for (int i = 0; i < n; ++i) {
      vx += J[(3 * b) * n + i] * v[i];
      vz += J[(3 * b + 1) * n + i] * v[i];
      w += J[(3 * b + 2) * n + i] * v[i];
    }
    double p[3], lv[3];
    to_ode(com[b].x, 0, com[b].z, p);
    to_ode(vx, 0, vz, lv);
    dBodySetPosition(bodies_[b], p[0], p[1], p[2]);
    set_ode_pitch(bodies_[b], pitch[b]);
    dBodySetLinearVel(bodies_[b], lv[0], lv[1], lv[2]);
    dBodySetAngularVel(bodies_[b], 0, 0, -w);  // pitch rate about +y is -Z in ODE
    dBodySetForce(bodies_[b], 0, 0, 0);
    dBodySetTorque(bodies_[b], 0, 0, 0);
  }
  root_pitch_ = q[2];
  q_.assign(q, q + n);
  v_.assign(v, v + n);
}

PlanarModel::~PlanarModel() {
  for (dGeomID g : geoms_) dGeomDestroy(g);
  if (floor_) dGeomDestroy(floor_);
  if (contacts_) dJointGroupDestroy(contacts_);
}

void PlanarModel::set_qpos(const double* qpos) {
  const std::vector<double> zero(3 + num_joints(), 0.0);
  place(qpos, zero.data());
}

void PlanarModel::add_contacts() {
  const double h = spec_.timestep;
  double k, b;
  solref_kb(spec_.contact_soft, k, b);
  dContactGeom cg[4];
  last_contacts_ = 0;
  for (const auto& [c1, c2] : pairs_) {
    const dGeomID g1 = geoms_[c1];
    const dGeomID g2 = c2 < 0 ? floor_ : geoms_[c2];
    const int n = dCollide(g1, g2, 4, cg, sizeof(dContactGeom));
    if (n == 0) continue;
    const double mu = c2 < 0 ? std::max(spec_.capsules[c1].friction, spec_.floor_friction)
                             : std::max(spec_.capsules[c1].friction, spec_.capsules[c2].friction);
    dBodyID b1 = dGeomGetBody(g1), b2 = dGeomGetBody(g2);
    const double tran = body_invweight_tran_[spec_.capsules[c1].body] +
                        (c2 < 0 ? 0.0 : body_invweight_tran_[spec_.capsules[c2].body]);
    for (int i = 0; i < n; ++i) {
      dContactGeom g = cg[i];
      // ODE puts a capsule-plane contact at the capsule's deepest point, MuJoCo (mjc_PlaneCapsule) halfway
      // between the two surfaces; capsule-capsule contacts are midpoints in both. The point sets the
      // rows' lever arms and the contact velocity in aref.
      if (c2 < 0)
        for (int a = 0; a < 3; ++a) g.pos[a] += g.normal[a] * g.depth / 2;
      // In-plane tangent (ODE Z is MuJoCo's -y, the out-of-plane axis; contact normals lie in the plane).
      const double t[3] = {g.normal[1], -g.normal[0], 0.0};
      double v_n = 0, v_t = 0;
      for (int side = 0; side < 2; ++side) {
        const dBodyID body = side == 0 ? b1 : b2;
        if (!body) continue;
        dVector3 v;
        dBodyGetPointVel(body, g.pos[0], g.pos[1], g.pos[2], v);
        const double sign = side == 0 ? 1.0 : -1.0;
        v_n += sign * (v[0] * g.normal[0] + v[1] * g.normal[1] + v[2] * g.normal[2]);
        v_t += sign * (v[0] * t[0] + v[1] * t[1]);
      }
      // MuJoCo's pyramidal cone (condim 3, impratio 1; mj_instantiateContact, mj_makeImpedance): 4 edge
      // rows J_e = J_n +- mu J_t1, J_n +- mu J_t2, each a one-sided soft constraint f_e >= 0 with
      // R_e = 2 mu^2 R_0, R_0 = (1-d)/d * tran (1 + mu^2), and reference acceleration
      // aref_e = -B J_e v - K d pos. Each edge switches off on its own (f_e = 0 once J_e a > aref_e), so
      // the cone is not a plain |f_t| <= mu f_n bound: all four edges carry load only while
      // |f_t| <= mu f_n / 2; above that the edge opposing the slip drops out and normal and friction
      // forces couple. (A single normal row plus a friction row bounded by mu f_n, which is exact only
      // in the all-edges regime, gave single-step velocity errors 100x larger and, over episodes, a
      // cheetah twice as fast as MuJoCo's under random actions and a walker that stayed propped up.)
      // We keep MuJoCo's rows: the two in-plane edges exactly, and the two out-of-plane edges (equal
      // forces, nothing moves along y) as one row J_n with R_e / 2. Each is an ODE contact row of unit
      // direction u = J_e / s (s = |n + mu t| = sqrt(1 + mu^2)) solving J_u v' = c - cfm f_u with
      // f_e = f_u / s, f_u >= 0; MuJoCo's J_e a = aref_e - R_e f_e with v' = v + h a gives
      // cfm = h R_e / s^2 and c = J_u v + h aref_e / s.
      const double d = impedance(spec_.contact_soft, g.depth);
      const double r0 = (1 - d) / d * tran * (1 + mu * mu);
      const double r_edge = 2 * mu * mu * r0;
      for (int edge = 0; edge < 3; ++edge) {
        const double tsign = edge == 0 ? 1.0 : edge == 1 ? -1.0 : 0.0;
        const double s = std::sqrt(1 + tsign * tsign * mu * mu);
        const double r = edge == 2 ? r_edge / 2 : r_edge;
        const double v_u = (v_n + tsign * mu * v_t) / s;  // J_u v
        dContact contact{};
        contact.geom = g;
        for (int a = 0; a < 3; ++a) contact.geom.normal[a] = (g.normal[a] + tsign * mu * t[a]) / s;
        contact.surface.mode = dContactSoftERP | dContactSoftCFM | dContactMotionN;
        contact.surface.mu = 0;  // one row along u
        contact.surface.soft_erp = 0;  // the whole right-hand side goes through motionN
        contact.surface.soft_cfm = h * r / (s * s);
        contact.surface.motionN = (1 - h * b) * v_u + h * k * d * g.depth / s;
        dJointID cj = dJointCreateContact(world_.id(), contacts_, &contact);
        dJointAttach(cj, b1, b2);
      }
      ++last_contacts_;
    }
  }
}

void PlanarModel::step(const double* ctrl) {
  // MuJoCo's mj_step with the Euler integrator, in generalized coordinates: forces at (q, v), the
  // constraint forces (contacts, limits, and the armature rows) from ODE's LCP on the bodies placed at
  // (q, v), the implicit-damping correction, then v' and q' = q + h v'.
  const double h = spec_.timestep;
  const int n = 3 + num_joints(), nb = num_bodies();
  // Kinematics and Jacobians at q_, computed when the bodies were placed there.
  std::vector<P2> origin = kin_origin_, anchor = kin_anchor_;
  const std::vector<P2>& com = kin_com_;
  const std::vector<double>& J = kin_J_;
  std::vector<double> M;
  mass_matrix(J, M);

  // Coriolis and centripetal terms of qfrc_bias (J^T W Jdot v), as body forces -m a_c, where a_c is
  // each COM's acceleration at zero joint accelerations: a point P of body b accelerates by
  // -omega_b^2 (P - anchor_b) relative to the body's anchor (rigid rotation, no angular acceleration).
  // ODE adds w x I w itself, which is 0 for rotation about a principal axis normal to the plane.
  {
    std::vector<double> omega(nb);
    std::vector<P2> acc(nb);
    anchor[0] = origin[0];
    for (int bi = 0; bi < nb; ++bi) {
      const auto& s = spec_.bodies[bi];
      if (bi == 0) {
        omega[0] = v_[2];
        acc[0] = {0, 0};
      } else {
        const int p = s.parent;
        omega[bi] = omega[p] + s.axis_sign * v_[2 + bi];
        const double w2 = omega[p] * omega[p];
        acc[bi] = {acc[p].x - w2 * (anchor[bi].x - anchor[p].x), acc[p].z - w2 * (anchor[bi].z - anchor[p].z)};
      }
      const double w2 = omega[bi] * omega[bi];
      const double ax = acc[bi].x - w2 * (com[bi].x - anchor[bi].x);
      const double az = acc[bi].z - w2 * (com[bi].z - anchor[bi].z);
      double f[3];
      to_ode(-s.mass * ax, 0, -s.mass * az, f);
      dBodyAddForce(bodies_[bi], f[0], f[1], f[2]);
    }
  }

  double k, b;
  solref_kb(spec_.limit_soft, k, b);
  for (int jn = 0; jn < num_joints(); ++jn) {
    const auto& s = spec_.bodies[jn + 1];
    Joint& j = joints_[jn];
    const double q = q_[3 + jn], qd = v_[3 + jn];
    // Actuator, spring and damping are explicit in the solve (qfrc_actuator + qfrc_passive); the
    // damping is made implicit below.
    const double tau = j.axis_z * (s.gear * ctrl[jn] - s.stiffness * q - s.damping * qd);
    dBodyAddTorque(bodies_[jn + 1], 0, 0, tau);
    dBodyAddTorque(bodies_[s.parent], 0, 0, -tau);
    dJointSetAMotorParam(j.motor, dParamVel, qd);
    dJointSetAMotorAngle(j.motor, 1, q);
    // Soft limit (MuJoCo activates it when the limit is violated at the start of the step): row
    // J v' = qd_sep + h aref - h R f, aref = -B qd_sep + K d violation, R = dof_invweight0 (1-d)/d.
    // ODE's stop row has c = stop_erp * violation / h, so the whole c goes through the stop ERP.
    double violation = 0, v_sep = 0;
    if (q < s.range_lo) {
      violation = s.range_lo - q;
      v_sep = qd;
    } else if (q > s.range_hi) {
      violation = q - s.range_hi;
      v_sep = -qd;
    }
    if (violation > 0) {
      const double d = impedance(spec_.limit_soft, violation);
      const double r = j.limit_inv_mass * (1 - d) / d;
      const double c = h * k * d * violation + (1 - h * b) * v_sep;
      dJointSetAMotorParam(j.motor, dParamStopERP2, c * h / violation);
      dJointSetAMotorParam(j.motor, dParamStopCFM2, h * r);
    }
  }

  add_contacts();
  world_.step(h);
  dJointGroupEmpty(contacts_);
  time_ += h;

  // Out-of-plane residual of the raw ODE step (the placement below removes it).
  double worst = 0;
  for (dBodyID body : bodies_) {
    const dReal* p = dBodyGetPosition(body);
    const dReal* qt = dBodyGetQuaternion(body);
    worst = std::max({worst, std::abs(p[2]), 2 * std::abs(qt[1]), 2 * std::abs(qt[2])});
  }
  last_out_of_plane_ = worst;

  // Generalized velocity after the solve. ODE's body velocities satisfy the joints at the start
  // configuration, V' = J(q) v': recover v' by the kinetic-energy-weighted projection
  // (J^T W J + A) v' = J^T W V' + A qdot_hinge (exact for V' in the range of J, robust to the solver's
  // residual).
  std::vector<double> rhs(n, 0.0);
  for (int bi = 0; bi < nb; ++bi) {
    const auto& s = spec_.bodies[bi];
    const auto vm = from_ode(dBodyGetLinearVel(bodies_[bi]));
    const double w = -dBodyGetAngularVel(bodies_[bi])[2];
    for (int i = 0; i < n; ++i)
      rhs[i] += s.mass * (J[(3 * bi) * n + i] * vm[0] + J[(3 * bi + 1) * n + i] * vm[2]) + s.iyy * J[(3 * bi + 2) * n + i] * w;
  }
  for (int jn = 0; jn < num_joints(); ++jn)
    rhs[3 + jn] += spec_.bodies[jn + 1].armature * joints_[jn].axis_z *
                   (dBodyGetAngularVel(bodies_[jn + 1])[2] - dBodyGetAngularVel(bodies_[spec_.bodies[jn + 1].parent])[2]);
  const std::vector<double> v_ode = solve_spd(M, rhs);

  // MuJoCo's implicit damping (mj_Euler): the solver saw explicit damping; then
  // (M + h B) qacc' = M qacc, i.e. the correction acts on the whole acceleration, constraint forces
  // included. With delta = h (qacc' - qacc): (M + h B) delta = -h B (v_ode - v).
  std::vector<double> A(M), r(n, 0.0);
  for (int jn = 0; jn < num_joints(); ++jn) {
    const double hb = h * spec_.bodies[jn + 1].damping;
    A[(3 + jn) * n + 3 + jn] += hb;
    r[3 + jn] = -hb * (v_ode[3 + jn] - v_[3 + jn]);
  }
  const std::vector<double> delta = solve_spd(A, r);
  std::vector<double> v_new(n), q_new(n);
  for (int i = 0; i < n; ++i) {
    v_new[i] = v_ode[i] + delta[i];
    q_new[i] = q_[i] + h * v_new[i];  // mj_integratePos: slides and hinges are linear in qvel
  }
  place(q_new.data(), v_new.data());
}

double PlanarModel::qpos(int i) const { return q_[i]; }
double PlanarModel::qvel(int i) const { return v_[i]; }

P2 PlanarModel::body_com(int b) const {
  const auto p = from_ode(dBodyGetPosition(bodies_[b]));
  return {p[0], p[2]};
}

double PlanarModel::body_pitch(int b) const {
  if (b == 0) return root_pitch_;
  return ode_pitch(bodies_[b]);
}

P2 PlanarModel::body_origin(int b) const {
  const P2 c = body_com(b);
  const P2 off = rotate(ode_pitch(bodies_[b]), spec_.bodies[b].com);
  return {c.x - off.x, c.z - off.z};
}

P2 PlanarModel::com() const {
  double x = 0, z = 0, m = 0;
  for (int b = 0; b < num_bodies(); ++b) {
    const P2 c = body_com(b);
    const double mb = spec_.bodies[b].mass;
    x += mb * c.x;
    z += mb * c.z;
    m += mb;
  }
  return {x / m, z / m};
}

P2 PlanarModel::com_velocity() const {
  double x = 0, z = 0, m = 0;
  for (int b = 0; b < num_bodies(); ++b) {
    const auto v = from_ode(dBodyGetLinearVel(bodies_[b]));
    const double mb = spec_.bodies[b].mass;
    x += mb * v[0];
    z += mb * v[2];
    m += mb;
  }
  return {x / m, z / m};
}

double PlanarModel::body_mass(int b) const {
  dMass m;
  dBodyGetMass(bodies_[b], &m);
  return m.mass;
}

double PlanarModel::total_mass() const {
  double m = 0;
  for (int b = 0; b < num_bodies(); ++b) m += body_mass(b);
  return m;
}

void PlanarModel::capsule_pose(int c, std::array<double, 3>& center, std::array<double, 3>& axis) const {
  const dReal* p = dGeomGetPosition(geoms_[c]);
  const dReal* r = dGeomGetRotation(geoms_[c]);
  const double z_axis[3] = {r[2], r[6], r[10]};
  center = from_ode(p);
  center[1] += spec_.bodies[spec_.capsules[c].body].y_offset;
  axis = from_ode(z_axis);
}

double PlanarModel::lowest_point() const {
  double lowest = 1e300;
  for (const auto& [c1, c2] : pairs_) {
    if (c2 >= 0) continue;
    std::array<double, 3> center, axis;
    capsule_pose(c1, center, axis);
    const auto& s = spec_.capsules[c1];
    const double end_z = center[2] - std::abs(axis[2]) * s.half_length;
    lowest = std::min(lowest, end_z - s.radius);
  }
  return lowest;
}

render::Material white_floor_grid() {
  render::Material grid;
  grid.rgba = {1, 1, 1, 1};
  grid.textured = true;
  grid.reflectance = 0.2f;
  grid.checker.rgb1 = {0.1f, 0.1f, 0.1f};
  grid.checker.rgb2 = {0.2f, 0.2f, 0.2f};
  grid.checker.mark_rgb = {0.1f, 0.1f, 0.1f};
  grid.checker.square = 1.0;
  return grid;
}

void append_capsules(const PlanarModel& model, const render::Material& material, std::vector<render::Geom>& out) {
  for (int c = 0; c < static_cast<int>(model.spec().capsules.size()); ++c) {
    std::array<double, 3> center, axis;
    model.capsule_pose(c, center, axis);
    const auto& s = model.spec().capsules[c];
    // Local z along the axis, local y = world y (the capsules stay in x-z planes), x = y cross z.
    const double ax = axis[0], az = axis[2];
    out.push_back(render::Geom{render::Shape::Capsule, {s.radius, s.half_length, 0}, center,
                               {az, 0, ax, 0, 1, 0, -ax, 0, az}, material});
  }
}

}  // namespace dn::envs::planar
