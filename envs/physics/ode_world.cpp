#include "envs/physics/ode_world.h"

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <mutex>
#include <numbers>
#include <string>

#include "core/error.h"

namespace dn::envs {
namespace {

std::string format_ode_message(const char* kind, int errnum, const char* msg, va_list ap) {
  char text[512];
  std::vsnprintf(text, sizeof text, msg, ap);
  return std::string("ODE ") + kind + " " + std::to_string(errnum) + ": " + text;
}

// ODE calls exit()/abort() after these return, so they must not return: they throw.
void throw_on_ode_error(int errnum, const char* msg, va_list ap) {
  throw Error(DN_EINTERNAL, format_ode_message("error", errnum, msg, ap));
}
void throw_on_ode_debug(int errnum, const char* msg, va_list ap) {
  throw Error(DN_EINTERNAL, format_ode_message("debug check", errnum, msg, ap));
}
// Messages are warnings; ODE continues after them. Keep stderr quiet: the C API has no log sink yet.
void ignore_ode_message(int, const char*, va_list) {}

}  // namespace

void ensure_ode_ready() {
  static std::once_flag once;
  std::call_once(once, [] {
    dSetErrorHandler(throw_on_ode_error);
    dSetDebugHandler(throw_on_ode_debug);
    dSetMessageHandler(ignore_ode_message);
    if (!dInitODE2(0)) throw Error(DN_EINTERNAL, "ODE initialisation (dInitODE2) failed");
  });
  thread_local bool thread_ready = false;
  if (!thread_ready) {
    if (!dAllocateODEDataForThread(dAllocateMaskAll))
      throw Error(DN_ENOMEM, "ODE could not allocate its per-thread data");
    thread_ready = true;
  }
}

OdeWorld::OdeWorld() {
  ensure_ode_ready();
  world_ = dWorldCreate();
  // ODE's default stepping implementation is one global object without locks: two worlds stepped on two
  // threads corrupt it. Each world gets its own (single-threaded) implementation instead.
  threading_ = dThreadingAllocateSelfThreadedImplementation();
  if (!threading_) throw Error(DN_ENOMEM, "ODE could not allocate a threading implementation");
  dWorldSetStepThreadingImplementation(world_, dThreadingImplementationGetFunctions(threading_), threading_);
  dWorldSetGravity(world_, 0, 0, -9.81);
  // Disabling bodies at rest would make trajectories depend on thresholds MuJoCo does not have.
  dWorldSetAutoDisableFlag(world_, 0);
}

OdeWorld::~OdeWorld() {
  if (world_) {
    dWorldSetStepThreadingImplementation(world_, nullptr, nullptr);
    dWorldDestroy(world_);
  }
  if (threading_) dThreadingFreeImplementation(threading_);
}

void OdeWorld::step(double dt) {
  ensure_ode_ready();
  if (!dWorldStep(world_, dt)) throw Error(DN_ENOMEM, "ODE dWorldStep ran out of memory");
}

void DampedHinge::create(dWorldID world, dBodyID body1, dBodyID body2,
                         const std::array<double, 3>& anchor, const std::array<double, 3>& axis,
                         double damping) {
  hinge = dJointCreateHinge(world, nullptr);
  dJointAttach(hinge, body1, body2);
  dJointSetHingeAnchor(hinge, anchor[0], anchor[1], anchor[2]);
  dJointSetHingeAxis(hinge, axis[0], axis[1], axis[2]);
  if (damping > 0) {
    damper = dJointCreateAMotor(world, nullptr);
    dJointAttach(damper, body1, body2);
    dJointSetAMotorMode(damper, dAMotorUser);
    dJointSetAMotorNumAxes(damper, 1);
    dJointSetAMotorAxis(damper, 0, 1, axis[0], axis[1], axis[2]);
    dJointSetAMotorParam(damper, dParamVel, 0.0);
    dJointSetAMotorParam(damper, dParamFMax, dInfinity);
    dJointSetAMotorParam(damper, dParamCFM, 1.0 / damping);
  }
  angle_unwrapped = last_wrapped = dJointGetHingeAngle(hinge);
}

void DampedHinge::set_limits(double lo, double hi, double stop_erp, double stop_cfm) {
  dJointSetHingeParam(hinge, dParamLoStop, lo);
  dJointSetHingeParam(hinge, dParamHiStop, hi);
  dJointSetHingeParam(hinge, dParamStopERP, stop_erp);
  dJointSetHingeParam(hinge, dParamStopCFM, stop_cfm);
}

void DampedHinge::sync_angle() {
  const double wrapped = dJointGetHingeAngle(hinge);
  double delta = wrapped - last_wrapped;
  if (delta > std::numbers::pi) delta -= 2 * std::numbers::pi;
  if (delta < -std::numbers::pi) delta += 2 * std::numbers::pi;
  angle_unwrapped += delta;
  last_wrapped = wrapped;
}

void DampedHinge::reset_angle(double angle) {
  angle_unwrapped = angle;
  last_wrapped = dJointGetHingeAngle(hinge);
}

}  // namespace dn::envs
