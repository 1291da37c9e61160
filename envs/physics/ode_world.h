// RAII ownership of an ODE world, and the process-wide ODE setup that keeps ODE from aborting the host.
#pragma once

#include <ode/ode.h>

#include <array>

namespace dn::envs {

// Initialises ODE once per process and replaces its error, debug and message handlers: ODE's default
// handlers call exit() or abort(); ours throw dn::Error(DN_EINTERNAL), which the C ABI turns into a status.
// Also allocates ODE's per-thread data for the calling thread. Call before any ODE use on a thread.
void ensure_ode_ready();

// One ODE world (and a joint group for its joints). Bodies and joints created in it die with it.
class OdeWorld {
 public:
  OdeWorld();
  ~OdeWorld();
  OdeWorld(const OdeWorld&) = delete;
  OdeWorld& operator=(const OdeWorld&) = delete;

  dWorldID id() const { return world_; }
  // One step of the direct (Dantzig LCP) solver. dWorldQuickStep is avoided on purpose: it shuffles
  // constraint rows with ODE's process-wide dRand, so envs in one process would change each other.
  void step(double dt);

 private:
  dWorldID world_ = nullptr;
  dThreadingImplementationID threading_ = nullptr;
};

// A hinge with MuJoCo-style implicit viscous damping. ODE has no joint damping, and an explicit torque
// -c*qdot is inaccurate at large steps; an angular-motor row with target velocity 0, unbounded force and
// constraint-force-mixing 1/c makes the solver produce tau = -c*qdot(t+h), i.e. backward-Euler damping,
// which is what MuJoCo's Euler integrator does. (The hinge's own motor cannot be used: at a joint limit
// ODE applies a powered motor's full fmax as an explicit torque.)
struct DampedHinge {
  dJointID hinge = nullptr;
  dJointID damper = nullptr;
  double angle_unwrapped = 0.0;  // continuous angle (ODE's hinge angle wraps at +-pi)
  double last_wrapped = 0.0;

  void create(dWorldID world, dBodyID body1, dBodyID body2, const std::array<double, 3>& anchor,
              const std::array<double, 3>& axis, double damping);
  void set_limits(double lo, double hi, double stop_erp, double stop_cfm);
  void add_torque(double torque) { dJointAddHingeTorque(hinge, torque); }
  double rate() const { return dJointGetHingeAngleRate(hinge); }
  // Re-read the angle after a pose change or a step, keeping angle_unwrapped continuous.
  void sync_angle();
  // After the bodies were placed at a new configuration whose true angle is `angle`.
  void reset_angle(double angle);
};

}  // namespace dn::envs
