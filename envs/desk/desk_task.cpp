#include "envs/desk/desk_task.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "envs/desk/desk_image.h"

namespace dn::envs::desk {
namespace {

using render::Geom;
using render::Material;
using render::Shape;

// Geom kinds for the contact filter (the geoms' data pointers point at these).
enum class Kind { Static, Robot, Cap, Object };
Kind kStatic = Kind::Static, kRobot = Kind::Robot, kCap = Kind::Cap, kObject = Kind::Object;

Kind kind_of(dGeomID g) { return *static_cast<const Kind*>(dGeomGetData(g)); }

constexpr std::array<double, 3> kButtonX = {-0.45, -0.25, -0.05};
constexpr double kButtonY = 0.625, kDeskTop = 0.76, kCapCentre = 0.78, kCapRadius = 0.03, kCapHalf = 0.01;
constexpr double kLightY = 1.0, kLightZ = 1.1;
constexpr std::array<double, 3> kDeskX = {0.0, 1.3, 2.6};

// The free objects (envs.md §5.3): initial positions, sizes (sphere radius or box half extents), masses.
struct ObjectSpec {
  Shape shape;
  Vec3 size;
  Vec3 init;
  double mass;
  std::array<float, 4> rgba;
};
constexpr std::array<ObjectSpec, DeskPhysics::kObjects> kObjectSpecs = {{
    {Shape::Sphere, {0.04, 0, 0}, {-0.4, 0.7, 0.799}, 0.268083, {1, 0, 0.35f, 1}},
    {Shape::Box, {0.023, 0.023, 0.09}, {0.15, 0.78, 0.84978}, 0.38088, {0.7f, 0.9f, 0.9f, 1}},
    {Shape::Box, {0.08, 0.035, 0.015}, {0.15, 0.63, 0.77478}, 0.336, {0.61f, 1, 0.71f, 1}},
}};

// A static box of the desk group at desk offset dx (the desk_body collision boxes of §5.3).
struct Box {
  Vec3 pos, half;
};
std::vector<Box> desk_boxes(double dx) {
  std::vector<Box> b = {
      {{dx, 0.85, 0.735}, {0.6, 0.275, 0.025}},     // top
      {{dx - 0.42, 0.85, 0.66}, {0.17, 0.26, 0.05}},  // cabinets
      {{dx + 0.42, 0.85, 0.66}, {0.17, 0.26, 0.05}},
      {{dx, 1.115, 0.935}, {0.6, 0.01, 0.175}},   // back panel
      {{dx, 1.015, 1.1}, {0.6, 0.11, 0.01}},      // shelf
      {{dx - 0.59, 1.015, 0.935}, {0.01, 0.11, 0.175}},  // shelf walls and divider
      {{dx + 0.59, 1.015, 0.935}, {0.01, 0.11, 0.175}},
      {{dx, 1.015, 0.935}, {0.01, 0.11, 0.175}},
  };
  for (double sx : {-1.0, 1.0})
    for (double sy : {-1.0, 1.0}) b.push_back({{dx + sx * 0.565, 0.85 + sy * 0.235, 0.305}, {0.025, 0.025, 0.305}});
  return b;
}
// The bin's walls and floor (tilts of 5 degrees ignored).
std::vector<Box> bin_boxes(double dx) {
  const double x = dx + 0.4, y = 0.55;
  return {{{x - 0.12, y, 0.2}, {0.01, 0.11, 0.2}},
          {{x + 0.12, y, 0.2}, {0.01, 0.11, 0.2}},
          {{x, y - 0.12, 0.2}, {0.11, 0.01, 0.2}},
          {{x, y + 0.12, 0.2}, {0.11, 0.01, 0.2}},
          {{x, y, 0.05}, {0.1, 0.1, 0.005}}};
}
// The slide's panel and the drawer's front at their joint positions (static here).
Box slide_box(double dx, double q) { return {{dx - 0.3 + q, 0.89, 0.935}, {0.3, 0.01, 0.175}}; }
Box drawer_box(double dx, double q) { return {{dx, 0.85 - 0.25 + q, 0.655}, {0.24, 0.01, 0.05}}; }

dGeomID add_static_box(dSpaceID space, const Box& b) {
  dGeomID g = dCreateBox(space, 2 * b.half[0], 2 * b.half[1], 2 * b.half[2]);
  dGeomSetPosition(g, b.pos[0], b.pos[1], b.pos[2]);
  dGeomSetData(g, &kStatic);
  return g;
}

void place_body(dBodyID body, const Vec3& p) {
  dMatrix3 r;
  dRSetIdentity(r);
  dBodySetPosition(body, p[0], p[1], p[2]);
  dBodySetRotation(body, r);
  dBodySetLinearVel(body, 0, 0, 0);
  dBodySetAngularVel(body, 0, 0, 0);
}

Material solid(float r, float g, float b, float a = 1) {
  Material m;
  m.rgba = {r, g, b, a};
  return m;
}

}  // namespace

DeskPhysics::DeskPhysics() {
  const dWorldID w = world_.id();
  space_ = dSimpleSpaceCreate(nullptr);
  contacts_ = dJointGroupCreate(0);
  arm_ = std::make_unique<PandaArm>(w, space_, &kRobot);

  dGeomSetData(dCreatePlane(space_, 0, 0, 1, 0), &kStatic);
  for (const Box& b : desk_boxes(0)) add_static_box(space_, b);
  for (const Box& b : bin_boxes(0)) add_static_box(space_, b);
  slide_geom_ = add_static_box(space_, slide_box(0, 0));
  drawer_geom_ = add_static_box(space_, drawer_box(0, 0));

  for (int c = 0; c < 3; ++c) {
    caps_[c] = dBodyCreate(w);
    dMass m;
    dMassSetCylinderTotal(&m, kButtonMass, 3, kCapRadius, 2 * kCapHalf);
    dBodySetMass(caps_[c], &m);
    dBodySetGravityMode(caps_[c], 0);
    place_body(caps_[c], {kButtonX[c], kButtonY, kCapCentre});
    dGeomID g = dCreateCylinder(space_, kCapRadius, 2 * kCapHalf);
    dGeomSetBody(g, caps_[c]);
    dGeomSetData(g, &kCap);
    button_joints_[c] = dJointCreateSlider(w, nullptr);
    dJointAttach(button_joints_[c], caps_[c], nullptr);
    dJointSetSliderAxis(button_joints_[c], 0, 0, 1);
    dJointSetSliderParam(button_joints_[c], dParamLoStop, -kButtonTravel);
    dJointSetSliderParam(button_joints_[c], dParamHiStop, 0.0);
    dJointSetSliderParam(button_joints_[c], dParamStopERP, 0.2);
    dJointSetSliderParam(button_joints_[c], dParamStopCFM, 1e-5);
  }

  for (int i = 0; i < kObjects; ++i) {
    const ObjectSpec& s = kObjectSpecs[i];
    objects_[i] = dBodyCreate(w);
    dMass m;
    dGeomID g;
    if (s.shape == Shape::Sphere) {
      dMassSetSphereTotal(&m, s.mass, s.size[0]);
      g = dCreateSphere(space_, s.size[0]);
    } else {
      dMassSetBoxTotal(&m, s.mass, 2 * s.size[0], 2 * s.size[1], 2 * s.size[2]);
      g = dCreateBox(space_, 2 * s.size[0], 2 * s.size[1], 2 * s.size[2]);
    }
    dBodySetMass(objects_[i], &m);
    dGeomSetBody(g, objects_[i]);
    dGeomSetData(g, &kObject);
    place_body(objects_[i], s.init);
  }
}

DeskPhysics::~DeskPhysics() {
  // Bodies and joints die with the world (after this body); geoms and the contact group are ours.
  if (contacts_) dJointGroupDestroy(contacts_);
  if (space_) dSpaceDestroy(space_);  // destroys its geoms (cleanup mode on by default)
}

void DeskPhysics::reset(Rng& rng) {
  // RoboDesk's draw order (robodesk.py reset).
  drawer_q_ = -0.10 * rng.uniform();
  slide_q_ = 0.20 * rng.uniform();
  std::array<Vec3, kObjects> p;
  for (int i = 0; i < kObjects; ++i) p[i] = kObjectSpecs[i].init;
  p[2][0] += 0.3 * rng.uniform();
  p[2][1] += 0.07 * rng.uniform();
  p[0][0] += 0.48 * rng.uniform();
  p[0][1] += 0.08 * rng.uniform();
  p[1][0] += 0.3 * rng.uniform() + 0.05;
  p[1][1] += 0.05 * rng.uniform();
  std::array<double, Panda::kJoints> q;
  for (int j = 0; j < Panda::kJoints; ++j)
    q[j] = Panda::kInitPose[j] + 0.15 * rng.uniform(Panda::kCtrlLow[j], Panda::kCtrlHigh[j]);

  const Box slide = slide_box(0, slide_q_), drawer = drawer_box(0, drawer_q_);
  dGeomSetPosition(slide_geom_, slide.pos[0], slide.pos[1], slide.pos[2]);
  dGeomSetPosition(drawer_geom_, drawer.pos[0], drawer.pos[1], drawer.pos[2]);
  for (int i = 0; i < kObjects; ++i) place_body(objects_[i], p[i]);
  for (int c = 0; c < 3; ++c) place_body(caps_[c], {kButtonX[c], kButtonY, kCapCentre});
  arm_->set_configuration(q.data());
}

void DeskPhysics::near_callback(void* data, dGeomID a, dGeomID b) {
  auto* self = static_cast<DeskPhysics*>(data);
  const Kind ka = kind_of(a), kb = kind_of(b);
  if (ka == kb && ka != Kind::Object) return;  // static-static, robot-robot, cap-cap
  if ((ka == Kind::Cap && kb == Kind::Static) || (ka == Kind::Static && kb == Kind::Cap)) return;
  constexpr int kMaxContacts = 8;
  dContact contact[kMaxContacts];
  const int n = dCollide(a, b, kMaxContacts, &contact[0].geom, sizeof(dContact));
  const dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
  for (int i = 0; i < n; ++i) {
    dSurfaceParameters& s = contact[i].surface;
    s.mode = dContactApprox1 | dContactSoftERP | dContactSoftCFM;
    s.mu = 1.0;
    s.soft_erp = 0.2;
    s.soft_cfm = 1e-5;
    dJointID j = dJointCreateContact(self->world_.id(), self->contacts_, &contact[i]);
    dJointAttach(j, ba, bb);
  }
}

void DeskPhysics::collide() { dSpaceCollide(space_, this, &DeskPhysics::near_callback); }

void DeskPhysics::physics_step(const std::array<double, Panda::kJoints>& ctrl) {
  arm_->apply_servos(ctrl);
  for (int c = 0; c < 3; ++c) {
    const double q = dJointGetSliderPosition(button_joints_[c]);
    const double qd = dJointGetSliderPositionRate(button_joints_[c]);
    dJointAddSliderForce(button_joints_[c], -kButtonStiffness * q - kButtonDamping * qd);
  }
  collide();
  world_.step(kTimestep);
  dJointGroupEmpty(contacts_);
  arm_->sync();
}

void DeskPhysics::control_step(const double* action) {
  ensure_ode_ready();  // collision runs before OdeWorld::step, and may be on a new thread
  const auto ctrl = Panda::targets_from_action(arm_->qpos().data(), arm_->end_effector(), action);
  for (int i = 0; i < kSubsteps; ++i) physics_step(ctrl);
}

double DeskPhysics::button_q(int colour) const { return dJointGetSliderPosition(button_joints_[colour]); }

Frame DeskPhysics::object_frame(int i) const {
  const dReal* p = dBodyGetPosition(objects_[i]);
  const dReal* r = dBodyGetRotation(objects_[i]);
  Frame f;
  f.pos = {p[0], p[1], p[2]};
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) f.rot[a * 3 + b] = r[a * 4 + b];
  return f;
}

DeskTvGreenHue::DeskTvGreenHue(const DeskNoiseConfig& noise, Rng noise_rng) : noise_(noise, noise_rng) {}

EnvConfig DeskTvGreenHue::env_config() {
  EnvConfig c;
  c.action_repeat = 2;
  c.max_control_steps = 1000;
  c.width = c.height = kImageSize;
  c.render_width = c.render_height = kRenderSize;
  c.supersample = 2;
  return c;
}

void DeskTvGreenHue::initialize_episode(Rng& rng) {
  physics_.reset(rng);
  noise_.reset();
  noise_.observe(physics_.light_q(kGreen));
}

void DeskTvGreenHue::control_step(const double* action) {
  physics_.control_step(action);
  noise_.step(physics_.light_q(kGreen));
}

double DeskTvGreenHue::distance_reward() const {
  const Vec3 ee = physics_.end_effector();
  const Vec3& b = DeskPhysics::kGreenButton;
  const double d = std::hypot(ee[0] - b[0], ee[1] - b[1], ee[2] - b[2]);
  return std::clamp(1.0 - d, 0.0, 1.0);
}

double DeskTvGreenHue::reward(double) const {
  const double r = 0.5 * tv_reward() + 0.25 * distance_reward() + 0.25 * (physics_.pressed(kGreen) ? 1.0 : 0.0);
  return std::clamp(r, 0.0, 1.0);
}

void DeskTvGreenHue::state(double* out) const {
  const auto& q = physics_.arm().qpos();
  const auto v = physics_.arm().qvel();
  std::copy(q.begin(), q.end(), out);
  std::copy(v.begin(), v.end(), out + 9);
  for (int i = 0; i < DeskPhysics::kObjects; ++i) {
    const Frame f = physics_.object_frame(i);
    std::copy(f.pos.begin(), f.pos.end(), out + 18 + 3 * i);
  }
  for (int c = 0; c < 3; ++c) {
    out[27 + c] = physics_.button_q(c);
    out[30 + c] = physics_.light_q(c);
  }
  const Vec3 ee = physics_.end_effector();
  std::copy(ee.begin(), ee.end(), out + 33);
}

void DeskTvGreenHue::finish_frame(const uint8_t* rendered, int rendered_width, int rendered_height, uint8_t* out,
                                  int width, int height) const {
  if (rendered_width != kDeskRenderSize || rendered_height != kDeskRenderSize || width != kDeskImageSize ||
      height != kDeskImageSize)
    fail(DN_EINTERNAL, "desk frames are rendered at 180x180 and resized to 96x96");
  crop_and_resize(rendered, out);
}

void DeskTvGreenHue::describe_scene(render::Scene& scene, render::Camera& camera) const {
  const Material floor = solid(0.66f, 0.66f, 0.66f);
  const Material wood = solid(1.0f, 0.82f, 0.39f);       // rgba 2 x the wood texture's mean, clamped
  const Material dark_wood = solid(0.27f, 0.16f, 0.08f);  // drawer and slide: rgba .4 x wood
  const Material metal = solid(0.64f, 0.64f, 0.64f);
  const Material bin = solid(0.0f, 0.64f, 0.64f);
  const Material holder = solid(0.5f, 0.5f, 0.5f);
  const Material black = solid(0.0f, 0.0f, 0.0f);
  const std::array<Material, 3> colours = {solid(1, 0, 0), solid(0, 1, 0), solid(0, 0, 1)};
  auto& g = scene.geoms;
  g.clear();
  g.push_back(Geom{Shape::Plane, {5, 5, 0.1}, {0, 0, 0}, render::kIdentity, floor});

  // The TV: screen, bezel, stand.
  {
    Material screen = solid(1, 1, 1);
    screen.image = noise_.tv_texture().data();
    screen.image_width = screen.image_height = DeskNoise::kTvFace;
    screen.image_face = 3;
    g.push_back(Geom{Shape::Box, {2.3, 1e-6, 1.34}, {1.3, 1.825, 1.6}, render::kIdentity, screen});
    g.push_back(Geom{Shape::Box, {2.4, 0.03, 1.4}, {1.3, 1.86, 1.6}, render::kIdentity, solid(0.1f, 0.1f, 0.1f)});
    g.push_back(Geom{Shape::Box, {2.6, 0.2, 0.05}, {1.3, 1.825, 0.1}, render::kIdentity, solid(0.32f, 0.137f, 0.12f)});
  }

  const bool noisy = noise_.enabled();
  const double overlay = noise_.light_overlay_alpha();
  for (int d = 0; d < 3; ++d) {
    const double dx = kDeskX[d];
    const bool interactive = d == 0;
    for (const Box& b : desk_boxes(dx)) g.push_back(Geom{Shape::Box, b.half, b.pos, render::kIdentity, wood});
    for (const Box& b : bin_boxes(dx)) g.push_back(Geom{Shape::Box, b.half, b.pos, render::kIdentity, bin});
    const Box slide = slide_box(dx, interactive ? physics_.slide_q() : 0.0);
    const Box drawer = drawer_box(dx, interactive ? physics_.drawer_q() : 0.0);
    g.push_back(Geom{Shape::Box, slide.half, slide.pos, render::kIdentity, dark_wood});
    g.push_back(Geom{Shape::Box, drawer.half, drawer.pos, render::kIdentity, dark_wood});
    // Handles: the slide's bar (vertical, 11 cm in front) and the drawer's (horizontal, 6.5 cm in front).
    g.push_back(Geom{Shape::Capsule, {0.014, 0.08, 0}, {slide.pos[0], slide.pos[1] - 0.11, slide.pos[2]},
                     render::kIdentity, metal});
    g.push_back(Geom{Shape::Capsule, {0.014, 0.08, 0}, {drawer.pos[0], drawer.pos[1] - 0.11, drawer.pos[2] + 0.01},
                     {0, 0, 1, 0, 1, 0, -1, 0, 0}, metal});
    for (int c = 0; c < 3; ++c) {
      const double bx = dx + kButtonX[c];
      const double bq = interactive ? physics_.button_q(c) : 0.0;
      g.push_back(Geom{Shape::Cylinder, {0.035, 0.01, 0}, {bx, kButtonY, kDeskTop}, render::kIdentity, metal});
      g.push_back(Geom{Shape::Cylinder, {kCapRadius, kCapHalf, 0}, {bx, kButtonY, kCapCentre + bq}, render::kIdentity,
                       colours[c]});
      // The light: a grey holder plate, the black disk (top 1.112), and the coloured disk.
      g.push_back(Geom{Shape::Cylinder, {0.08, 0.002, 0}, {bx, kLightY, kLightZ + 0.009}, render::kIdentity, holder});
      g.push_back(Geom{Shape::Cylinder, {0.06, 0.001, 0}, {bx, kLightY, kLightZ + 0.011}, render::kIdentity, black});
      if (!interactive) continue;
      if (noisy) {
        // The overlays follow the button readings; DeskNoise has the green one (noisy), the red and
        // blue lights use their noise-free readings -q / 0.005.
        const double alpha = c == kGreen ? overlay
                                         : std::clamp((-physics_.light_q(c) / 0.005 - 0.12) * 6 + 0.4, -1.0, 1.0);
        const float a = static_cast<float>(std::abs(alpha));
        if (a <= 0) continue;
        Material m = alpha > 0 ? colours[c] : solid(0.3f, 0.3f, 0.3f);
        m.rgba[3] = a;
        g.push_back(Geom{Shape::Cylinder, {0.06, 0.0075, 0}, {bx, kLightY, kLightZ + 0.005}, render::kIdentity, m});
      } else {
        // The rise cylinder (alpha 0.4) lifts with the light joint and shows above the black disk past 4.5 mm.
        Material m = colours[c];
        m.rgba[3] = 0.4f;
        const double lift = -physics_.light_q(c);
        g.push_back(Geom{Shape::Cylinder, {0.06, 0.0075, 0}, {bx, kLightY, kLightZ + lift}, render::kIdentity, m});
      }
    }
  }

  for (int i = 0; i < DeskPhysics::kObjects; ++i) {
    const Frame f = physics_.object_frame(i);
    g.push_back(Geom{kObjectSpecs[i].shape, kObjectSpecs[i].size, f.pos, f.rot, solid(0, 0, 0)});
    g.back().material.rgba = kObjectSpecs[i].rgba;
  }
  physics_.arm().describe(g, solid(0.95f, 0.99f, 0.92f));

  noise_.lights(scene.lights, scene);
  scene.skybox.rgb1 = scene.skybox.rgb2 = {0, 0, 0};
  scene.skybox.mark_probability = 0;
  camera = noise_.camera();
}

}  // namespace dn::envs::desk
