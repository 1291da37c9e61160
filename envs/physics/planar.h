// Planar articulated bodies in ODE, as DeepMind Control's cheetah and walker build them in MuJoCo: a root
// body moving in the x-z plane (slide x, slide z, hinge y), a tree of hinges about +-y below it, capsule
// geoms that touch a floor plane (and each other, after MuJoCo's contype/conaffinity and parent-child
// rules), joint springs, implicit damping, armature and soft limits, MuJoCo-style soft contacts.
//
// Coordinates. Everything in this interface is in MuJoCo's frame (x forward, y out of the motion plane,
// z up) and MuJoCo's generalized coordinates. Inside, the ODE world is rotated so that the motion plane is
// ODE's XY plane: ODE (X, Y, Z) = MuJoCo (x, z, -y), gravity along -Y. Bodies that MuJoCo offsets along y
// (the walker's legs at +-0.05 m) sit at y = 0 in the physics: with no contacts between them and an
// infinite floor, an offset along the hinge axes changes nothing in the planar dynamics. The offset is
// kept for rendering.
//
// Integration is MuJoCo's (mj_step, Euler integrator) in generalized coordinates (q, v); ODE is the
// dynamics and constraint solver of each step:
//  1. The ODE bodies are placed at q with velocities J(q) v. Each joint is an ODE ball joint at the hinge
//     anchor (its in-plane rows hold the chain; nothing acts out of the plane, so no hinge or planar rows
//     are needed, and the LCP stays small). Forces at (q, v): gravity, actuators gear * ctrl, springs
//     -k q and explicit damping -c qdot (qfrc_passive), and the Coriolis/centripetal part of qfrc_bias
//     as body forces -m a_c (a_c: each COM's acceleration at zero joint accelerations).
//  2. ODE's LCP (dWorldStep) adds the constraint forces. Armature: one angular-motor row per joint with
//     target velocity qdot, unbounded force and CFM = h / a gives tau = -(a/h)(qdot' - qdot): the rotor
//     inertia a on the joint's diagonal of M, solved together with contacts and limits, as MuJoCo's M
//     includes armature. Limits and contacts: MuJoCo's soft constraints (mj_makeImpedance) give
//     (A + R) f = aref - a0 with aref = -B v - K d pos, R = (1-d)/d * diagApprox, K = 1/(dmax tc zeta)^2,
//     B = 2/(dmax tc); an ODE row solves J v' = c - cfm f, identical for cfm = h R and c = J v + h aref.
//     The pyramidal cone (condim 3) keeps MuJoCo's one-sided edge rows J_n +- mu J_t (R_e = 2 mu^2 R_0,
//     R_0 = (1-d)/d tran (1 + mu^2)), the two out-of-plane edges merged into one J_n row with R_e / 2;
//     each edge lets go on its own, as in MuJoCo (see add_contacts). Contact points are MuJoCo's
//     (midway between the surfaces). diagApprox is MuJoCo's body_invweight0 / dof_invweight0 from the
//     mass matrix at qpos0 (compute_invweight0).
//  3. v' is read back from ODE's body velocities (which lie in the range of J(q)), MuJoCo's implicit
//     damping is applied, (M + h D) qacc' = M qacc, and q' = q + h v'. The bodies are re-placed at
//     (q', v'), so ODE's own position update (and any out-of-plane round-off, measured first, see
//     last_out_of_plane()) never accumulates.
// What remains different from MuJoCo: ODE's collision routines (contact counts; capsule-plane and
// capsule-capsule give the same points here), ODE's Dantzig LCP instead of MuJoCo's Newton solver on the
// same soft-constraint problem, no torsional/rolling friction (unused at condim 3). Checked against
// MuJoCo 2.2.2 with DeepMind's XMLs: from the same (qpos, qvel), one step's qvel agrees to about 1e-6
// in contact, and 30-episode means from the same initial states agree to 0.1% (tests/envs).
#pragma once

#include <ode/ode.h>

#include <array>
#include <string>
#include <vector>

#include "envs/physics/ode_world.h"
#include "envs/render/scene.h"

namespace dn::envs::planar {

// A point or direction in MuJoCo's x-z plane.
struct P2 {
  double x = 0, z = 0;
};

// MuJoCo solref (timeconst, dampratio) and solimp (dmin, dmax, width, midpoint, power).
struct SoftParams {
  double timeconst = 0.02, dampratio = 1.0;
  double dmin = 0.9, dmax = 0.95, width = 0.001, midpoint = 0.5, power = 2.0;
};
// MuJoCo's impedance d(violation) (engine_core_constraint.c getimpedance), clamped to [1e-4, 0.9999].
double impedance(const SoftParams& p, double violation);

struct BodySpec {
  std::string name;
  int parent = -1;          // -1: the root, moving freely in the plane
  P2 pos;                   // body origin in the parent's frame (root: world) at qpos0; quats identity
  double y_offset = 0.0;    // MuJoCo y of the body origin (rendering only)
  double mass = 0.0;
  P2 com;                   // centre of mass in the body frame
  double ixx = 0, iyy = 0, izz = 0, ixz = 0;  // inertia about the COM, body frame
  // The hinge to the parent (not used for the root).
  P2 anchor;                // in the body frame
  int axis_sign = 1;        // +1: about +y, -1: about -y
  double range_lo = 0, range_hi = 0;
  double stiffness = 0, damping = 0, armature = 0, gear = 0;
};

struct CapsuleSpec {
  int body = 0;
  P2 center;                // in the body frame
  P2 axis;                  // unit, body frame
  double radius = 0, half_length = 0;
  unsigned contype = 1, conaffinity = 1;
  double friction = 1.0;    // sliding friction
};

struct ModelSpec {
  std::vector<BodySpec> bodies;  // parents before children; body 0 is the root
  std::vector<CapsuleSpec> capsules;
  double floor_friction = 1.0;
  unsigned floor_contype = 1, floor_conaffinity = 1;
  double timestep = 0.01;
  SoftParams limit_soft, contact_soft;
};

class PlanarModel {
 public:
  explicit PlanarModel(const ModelSpec& spec);
  ~PlanarModel();
  PlanarModel(const PlanarModel&) = delete;
  PlanarModel& operator=(const PlanarModel&) = delete;

  int num_bodies() const { return static_cast<int>(spec_.bodies.size()); }
  int num_joints() const { return num_bodies() - 1; }  // one hinge per non-root body, in body order
  const ModelSpec& spec() const { return spec_; }

  // Generalized coordinates in the order (root x, root z, root pitch, hinge 1..n); root x and z are the
  // root origin's displacement from its qpos0 position, as MuJoCo's slide joints. Velocities are zeroed.
  void set_qpos(const double* qpos);
  // Generalized position and velocity (same order), e.g. to restore a state.
  void set_state(const double* qpos, const double* qvel) { place(qpos, qvel); }
  // One physics step with joint controls ctrl[num_joints()] (torque = gear * ctrl).
  void step(const double* ctrl);

  double qpos(int i) const;  // i < 3 + num_joints()
  double qvel(int i) const;

  // MuJoCo quantities (world frame): body origin (xpos x, z), body pitch about +y (xmat = R_y(pitch)).
  P2 body_origin(int b) const;
  double body_pitch(int b) const;
  P2 body_com(int b) const;
  P2 com() const;                // whole-model centre of mass (= root subtree)
  P2 com_velocity() const;       // subtreelinvel of the root
  double body_mass(int b) const;
  double total_mass() const;
  // A capsule's world centre and unit axis (MuJoCo frame, y included), for rendering.
  void capsule_pose(int c, std::array<double, 3>& center, std::array<double, 3>& axis) const;
  // Lowest point of the capsules that collide with the floor (MuJoCo z; < 0 means penetration).
  double lowest_point() const;
  // Largest out-of-plane position (m) and rotation (rad) seen before projection in the last step.
  double last_out_of_plane() const { return last_out_of_plane_; }
  int last_contact_count() const { return last_contacts_; }
  double time() const { return time_; }

 private:
  struct Joint {
    dJointID hinge = nullptr;  // a ball joint at the hinge anchor (see the constructor)
    dJointID motor = nullptr;  // axis 0: damping + armature row; axis 1: the soft limit (user angle)
    double axis_z = 1;  // the joint axis in ODE coordinates is (0, 0, axis_z)
    double limit_inv_mass = 0;
  };
  void add_contacts();
  void compute_invweight0();
  void kinematics(const double* q, std::vector<P2>& origin, std::vector<double>& pitch, std::vector<P2>& com,
                  std::vector<P2>& anchor) const;
  // COM Jacobians: rows (3 b + 0: x, 1: z, 2: pitch), n = 3 + num_joints() columns.
  void jacobian(const double* q, std::vector<double>& J) const;
  void jacobian(const std::vector<P2>& origin, const std::vector<P2>& com, const std::vector<P2>& anchor,
                std::vector<double>& J) const;
  void mass_matrix(const std::vector<double>& J, std::vector<double>& M) const;
  // Place the ODE bodies at generalized position q with generalized velocity v.
  void place(const double* q, const double* v);

  ModelSpec spec_;
  OdeWorld world_;
  dJointGroupID contacts_ = nullptr;
  std::vector<dBodyID> bodies_;
  std::vector<P2> origin0_;   // body origins at qpos0 (world)
  std::vector<Joint> joints_;
  std::vector<double> body_invweight_tran_, body_invweight_rot_;
  std::vector<double> q_, v_;  // generalized state (MuJoCo qpos/qvel in PlanarModel order)
  // kinematics() and jacobian() at q_ (set by place()).
  std::vector<P2> kin_origin_, kin_com_, kin_anchor_;
  std::vector<double> kin_pitch_, kin_J_;
  std::vector<dGeomID> geoms_;
  dGeomID floor_ = nullptr;
  std::vector<std::pair<int, int>> pairs_;  // capsule pairs; second == -1: the floor
  double root_pitch_ = 0;
  double last_out_of_plane_ = 0;
  int last_contacts_ = 0;
  double time_ = 0;
};

// Denoised MDP's materials_white_floor.xml grid: grey checker, 1 m squares, reflectance 0.2.
render::Material white_floor_grid();

// Appends the model's capsules to a scene with one material.
void append_capsules(const PlanarModel& model, const render::Material& material, std::vector<render::Geom>& out);

}  // namespace dn::envs::planar
