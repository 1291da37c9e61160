#include "envs/desk/desk_noise.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "envs/distractors/camera_jitter.h"

namespace dn::envs::desk {
namespace {

constexpr double kTwoPi = 2 * std::numbers::pi;
constexpr double kDegree = std::numbers::pi / 180;

// The base (original RoboDesk) camera and the RD-TV offsets added after the jitter.
constexpr render::Vec3 kBaseLookat{0, 0.535, 1.1};
constexpr double kBaseDistance = 1.8, kBaseAzimuth = 90, kBaseElevation = -60;
constexpr double kElevationOffset = 13, kDistanceOffset = 1.15;
constexpr render::Vec3 kLookatOffset{0.875, 0.4, 0.875};

constexpr float kLightDiffuse = 0.3f, kLightSpecular = 0.3f;  // the scene's three lights, noise-free

void put(std::vector<uint64_t>& out, double x) { out.push_back(std::bit_cast<uint64_t>(x)); }
double take(const uint64_t*& in) { return std::bit_cast<double>(*in++); }

render::Vec3 forward(double azimuth_deg, double elevation_deg) {
  const double az = azimuth_deg * kDegree, el = elevation_deg * kDegree;
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

render::Vec3 lookfrom_of(const DeskCameraPose& pose) {
  const auto f = forward(pose.azimuth_deg, pose.elevation_deg);
  return {pose.lookat[0] - pose.distance * f[0], pose.lookat[1] - pose.distance * f[1],
          pose.lookat[2] - pose.distance * f[2]};
}

// RD-TV CameraManager's from2pose: the free-camera pose that looks from `from` at `at`.
DeskCameraPose pose_from_points(const render::Vec3& from, const render::Vec3& at) {
  const double dx = at[0] - from[0], dy = at[1] - from[1], dz = at[2] - from[2];
  DeskCameraPose pose;
  pose.lookat = at;
  pose.distance = std::sqrt(dx * dx + dy * dy + dz * dz);
  pose.elevation_deg = std::asin(dz / pose.distance) / kDegree;
  pose.azimuth_deg = std::atan2(dy, dx) / kDegree;
  return pose;
}

SmoothRandomWalkConfig camera_walk_config() {
  SmoothRandomWalkConfig c;  // pull 0.1, pull radius 0.075, accel std 0.005, decay 0.9, time scale 0.5
  c.pixels_per_unit = 1;
  return c;
}

}  // namespace

// ---- button sensor --------------------------------------------------------------------------------

void ButtonSensorNoise::reset() {
  c_ = rng_.normal();
  noise_ = kCorrelatedScale * c_ + kWhiteScale * rng_.normal();
}

void ButtonSensorNoise::step() {
  c_ = kAlpha * c_ + (1 - kAlpha) * rng_.normal();
  noise_ = kCorrelatedScale * c_ + kWhiteScale * rng_.normal();
}

void ButtonSensorNoise::save(std::vector<uint64_t>& out) const {
  rng_.save(out);
  put(out, c_);
  put(out, noise_);
}

void ButtonSensorNoise::load(const uint64_t*& in) {
  rng_.load(in);
  c_ = take(in);
  noise_ = take(in);
}

// ---- environment lights ---------------------------------------------------------------------------

const std::array<double, DeskLights::kCount> DeskLights::kSwingRadius{0.5, 1 / std::numbers::sqrt2, 1.0};
const std::array<double, DeskLights::kCount> DeskLights::kMeanSpeed{std::sqrt(5.0) / 30, 1.0 / 30,
                                                                   std::numbers::inv_sqrt3 / 30};
const std::array<double, DeskLights::kCount> DeskLights::kFlickerFrequency{1.0 / 15, std::sqrt(8.0) / 15,
                                                                          std::sqrt(28.0) / 15};

void DeskLights::reset() {
  t_ = 0;
  for (auto& a : angle_) {
    a = std::fmod(rng_.normal(), kTwoPi);
    if (a < 0) a += kTwoPi;
  }
  for (auto& p : phase_) p = rng_.normal();
  draw_brightness();
}

void DeskLights::step() {
  for (int i = 0; i < kCount; ++i) {
    const double speed = std::clamp(rng_.normal(kMeanSpeed[i], kMeanSpeed[i] / 2), 0.0, kMaxSpeed);
    angle_[i] = std::fmod(angle_[i] + speed, kTwoPi);
  }
  ++t_;
  draw_brightness();
}

void DeskLights::draw_brightness() {
  for (int i = 0; i < kCount; ++i) {
    const double mean = kFlickerMagnitude * std::sin(phase_[i] + static_cast<double>(t_) * kFlickerFrequency[i]) +
                        kFlickerOffset;
    const double flicker = std::clamp(rng_.normal(mean, kFlickerStd), 0.0, 1.0);
    const auto p0 = kInitialPos[i];
    const auto p = position(i);
    const double d0 = p0[0] * p0[0] + p0[1] * p0[1] + p0[2] * p0[2];
    const double d = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
    brightness_[i] = flicker * d0 / d;
  }
}

render::Vec3 DeskLights::position(int i) const {
  const auto p0 = kInitialPos[i];
  return {p0[0] + kSwingRadius[i] * std::sin(angle_[i]), p0[1] + kSwingRadius[i] * std::cos(angle_[i]), p0[2]};
}

render::Vec3 DeskLights::direction(int i) const {
  const auto p = position(i);
  const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
  return {-p[0] / n, -p[1] / n, -p[2] / n};
}

void DeskLights::save(std::vector<uint64_t>& out) const {
  rng_.save(out);
  out.push_back(static_cast<uint64_t>(t_));
  for (const auto* values : {&angle_, &phase_, &brightness_})
    for (double x : *values) put(out, x);
}

void DeskLights::load(const uint64_t*& in) {
  rng_.load(in);
  t_ = static_cast<long>(*in++);
  for (auto* values : {&angle_, &phase_, &brightness_})
    for (double& x : *values) x = take(in);
}

// ---- DeskNoise ------------------------------------------------------------------------------------

struct DeskNoise::Impl {
  Impl(const DeskNoiseConfig& c, Rng& rng)
      : config(c),
        tv_rng(rng.next_u64()),
        button(Rng(rng.next_u64())),
        lights(Rng(rng.next_u64())),
        lookfrom_walk(camera_walk_config(), Rng(rng.next_u64())),
        lookat_walk(camera_walk_config(), Rng(rng.next_u64())) {}

  DeskNoiseConfig config;
  Rng tv_rng;
  std::array<std::unique_ptr<NaturalVideo>, 2> videos;
  int roll = 0;  // kept in [0, kTvWidth)
  std::array<int, 2> frame{0, 0};
  ButtonSensorNoise button;
  DeskLights lights;
  SmoothRandomWalk3 lookfrom_walk, lookat_walk;
  double qpos = 0;  // the last light joint position given
  std::vector<uint8_t> filtered, concat;  // scratch
};

DeskNoise::DeskNoise(const DeskNoiseConfig& config, Rng rng)
    : impl_(std::make_unique<Impl>(config, rng)),
      tv_(static_cast<size_t>(kTvHeight) * kTvWidth * 3, 0),
      tv_texture_(static_cast<size_t>(kTvFace) * kTvFace * 3, 0) {
  Impl& m = *impl_;
  if (m.config.enabled) {
    VideoSourceConfig video = m.config.video;
    video.width = video.height = kTvSource;
    video.grayscale = false;
    video.nearest = true;
    for (auto& source : m.videos) source = std::make_unique<NaturalVideo>(video, m.tv_rng);
  }
  m.filtered.resize(static_cast<size_t>(kTvSource) * kTvSource * 3);
  m.concat.resize(tv_.size());
  compose_tv();
}

DeskNoise::~DeskNoise() = default;

bool DeskNoise::enabled() const { return impl_->config.enabled; }

void DeskNoise::reset() {
  Impl& m = *impl_;
  if (!m.config.enabled) return;
  m.roll = 0;
  for (int s = 0; s < 2; ++s) m.frame[s] = static_cast<int>(m.tv_rng.below(static_cast<uint64_t>(m.videos[s]->size())));
  m.button.reset();
  m.lights.reset();
  m.lookfrom_walk.reset();
  m.lookat_walk.reset();
}

void DeskNoise::step(double light_joint_qpos) {
  Impl& m = *impl_;
  if (m.config.enabled) {
    m.roll = (m.roll + 1) % kTvWidth;
    for (int s = 0; s < 2; ++s) m.frame[s] = (m.frame[s] + 1) % m.videos[s]->size();
    m.button.step();
    m.lights.step();
    m.lookfrom_walk.step();
    m.lookat_walk.step();
  }
  observe(light_joint_qpos);
}

void DeskNoise::observe(double light_joint_qpos) {
  Impl& m = *impl_;
  m.qpos = light_joint_qpos;
  reading_ = -light_joint_qpos / kReadingScale + (m.config.enabled ? m.button.noise() : 0.0);
  compose_tv();
}

void DeskNoise::filter_tv_frame(const uint8_t* in, int width, int height, uint8_t* out) {
  const double c = kContrast, s = kSharpen;
  const double f = 131 * (c + 127) / (127 * (131 - c));
  const cv::Mat src(height, width, CV_8UC3, const_cast<uint8_t*>(in));
  cv::Mat contrasted;
  cv::addWeighted(src, f, src, 0, 127 * (1 - f), contrasted);
  const cv::Mat kernel = (cv::Mat_<double>(3, 3) << 0, -s, 0, -s, 1 + 4 * s, -s, 0, -s, 0);
  cv::Mat dst(height, width, CV_8UC3, out);
  cv::filter2D(contrasted, dst, -1, kernel);
  if (dst.data != out) fail(DN_EINVAL, "filter_tv_frame: output was reallocated");
}

void DeskNoise::apply_hue(uint8_t* rgb, int pixels, double reading) {
  const double w = std::clamp(reading * kHueGain, 0.0, 1.0);
  if (w == 0) return;  // G (1 - 0) + 0 rounds back to G
  // numpy's round: half to even, which nearbyint gives in the default rounding mode.
  for (int i = 0; i < pixels; ++i) {
    uint8_t& g = rgb[i * 3 + 1];
    g = static_cast<uint8_t>(std::clamp(std::nearbyint(g * (1 - w) + 255 * w), 0.0, 255.0));
  }
}

void DeskNoise::compose_tv() {
  Impl& m = *impl_;
  constexpr int w = kTvWidth, h = kTvHeight, src = kTvSource;
  if (m.config.enabled) {
    // concat(src0, src1) along the width, then np.roll(shift = roll, axis = 1): out[:, (j + roll) % w] = in[:, j].
    for (int s = 0; s < 2; ++s) {
      filter_tv_frame(m.videos[s]->frame(m.frame[s]), src, src, m.filtered.data());
      for (int y = 0; y < h; ++y)
        std::copy_n(&m.filtered[static_cast<size_t>(y) * src * 3], src * 3, &m.concat[(static_cast<size_t>(y) * w + s * src) * 3]);
    }
    const size_t shift = static_cast<size_t>(m.roll) * 3, row = static_cast<size_t>(w) * 3;
    for (int y = 0; y < h; ++y) {
      const uint8_t* in = &m.concat[static_cast<size_t>(y) * row];
      uint8_t* out = &tv_[static_cast<size_t>(y) * row];
      std::copy(in, in + row - shift, out + shift);
      std::copy(in + row - shift, in + row, out);
    }
  } else {
    std::fill(tv_.begin(), tv_.end(), uint8_t{0});
  }
  apply_hue(tv_.data(), w * h, reading_);
  // Rows doubled into the 120 x 120 cube face (cv2.resize INTER_NEAREST 60 -> 120 rows: row y <- y / 2).
  for (int y = 0; y < kTvFace; ++y)
    std::copy_n(&tv_[static_cast<size_t>(y / 2) * w * 3], w * 3, &tv_texture_[static_cast<size_t>(y) * w * 3]);
}

double DeskNoise::tv_green_mean() const {
  uint64_t sum = 0;
  for (size_t i = 1; i < tv_.size(); i += 3) sum += tv_[i];
  return static_cast<double>(sum) / (static_cast<double>(kTvHeight) * kTvWidth * 255);
}

void DeskNoise::lights(std::vector<render::Light>& out, render::Scene& scene) const {
  const Impl& m = *impl_;
  const float b = m.config.enabled ? 0.9f : 0.4f;
  scene.headlight_ambient = {0.25f * b, 0.25f * b, 0.25f * b};
  scene.headlight_diffuse = {b, b, b};
  const float spec = 0.8f * b + 0.18f;
  scene.headlight_specular = {spec, spec, spec};
  out.assign(kLights, render::Light{});
  for (int i = 0; i < kLights; ++i) {
    render::Light& light = out[static_cast<size_t>(i)];
    light.directional = true;
    light.ambient = {0, 0, 0};
    light.specular = {kLightSpecular, kLightSpecular, kLightSpecular};
    light.spot_cutoff_deg = 180;
    if (m.config.enabled) {
      light.pos = m.lights.position(i);
      light.dir = m.lights.direction(i);
      const float d = static_cast<float>(m.lights.brightness(i));
      light.diffuse = {d, d, d};
    } else {
      const auto p = DeskLights::kInitialPos[static_cast<size_t>(i)];
      const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
      light.pos = p;
      light.dir = {-p[0] / n, -p[1] / n, -p[2] / n};
      light.diffuse = {kLightDiffuse, kLightDiffuse, kLightDiffuse};
    }
  }
}

double DeskNoise::light_overlay_alpha() const { return std::clamp((reading_ - 0.12) * 6 + 0.4, -1.0, 1.0); }

DeskCameraPose DeskNoise::camera_pose() const {
  const Impl& m = *impl_;
  DeskCameraPose pose;
  pose.lookat = kBaseLookat;
  pose.distance = kBaseDistance;
  pose.azimuth_deg = kBaseAzimuth;
  pose.elevation_deg = kBaseElevation;
  if (m.config.enabled) {
    auto from = lookfrom_of(pose), at = pose.lookat;
    const auto& jf = m.lookfrom_walk.position();
    const auto& ja = m.lookat_walk.position();
    for (int k = 0; k < 3; ++k) {
      from[k] += kLookfromScale * jf[k];
      at[k] += kLookatScale * ja[k];
    }
    pose = pose_from_points(from, at);
  }
  pose.elevation_deg += kElevationOffset;
  pose.distance += kDistanceOffset;
  for (int k = 0; k < 3; ++k) pose.lookat[k] += kLookatOffset[k];
  return pose;
}

render::Camera DeskNoise::camera() const { return camera_from_pose(camera_pose(), kFovyDeg); }

std::vector<std::string> DeskNoise::noise_state_names() const {
  if (!impl_->config.enabled) return {};
  std::vector<std::string> names = {"tv/roll", "tv/frame0", "tv/frame1", "sensor/offset", "sensor/corr"};
  for (int i = 0; i < kLights; ++i) {
    names.push_back("light" + std::to_string(i) + "/angle");
    names.push_back("light" + std::to_string(i) + "/brightness");
  }
  for (const char* point : {"lookfrom", "lookat"})
    for (const char* axis : {"x", "y", "z"}) names.push_back(std::string("camera/") + point + "_" + axis);
  return names;
}

int DeskNoise::noise_state_dim() const { return impl_->config.enabled ? 5 + 2 * kLights + 6 : 0; }

void DeskNoise::noise_state(double* out) const {
  const Impl& m = *impl_;
  if (!m.config.enabled) return;
  *out++ = m.roll;
  *out++ = m.frame[0];
  *out++ = m.frame[1];
  *out++ = m.button.noise();
  *out++ = m.button.correlated();
  for (int i = 0; i < kLights; ++i) {
    *out++ = m.lights.angle(i);
    *out++ = m.lights.brightness(i);
  }
  for (double x : m.lookfrom_walk.position()) *out++ = kLookfromScale * x;
  for (double x : m.lookat_walk.position()) *out++ = kLookatScale * x;
}

void DeskNoise::save_state(std::vector<uint64_t>& out) const {
  const Impl& m = *impl_;
  m.tv_rng.save(out);
  out.push_back(static_cast<uint64_t>(m.roll));
  out.push_back(static_cast<uint64_t>(m.frame[0]));
  out.push_back(static_cast<uint64_t>(m.frame[1]));
  m.button.save(out);
  m.lights.save(out);
  m.lookfrom_walk.save(out);
  m.lookat_walk.save(out);
  put(out, m.qpos);
}

void DeskNoise::load_state(const uint64_t*& in) {
  Impl& m = *impl_;
  m.tv_rng.load(in);
  const int roll = static_cast<int>(*in++);
  const int frame0 = static_cast<int>(*in++), frame1 = static_cast<int>(*in++);
  const auto bad_frame = [&](int f, int s) { return f < 0 || (m.config.enabled ? f >= m.videos[s]->size() : f != 0); };
  if (roll < 0 || roll >= kTvWidth || bad_frame(frame0, 0) || bad_frame(frame1, 1))
    fail(DN_EINVAL, "DeskNoise::load_state: TV state out of range (a state of another configuration?)");
  m.roll = roll;
  m.frame = {frame0, frame1};
  m.button.load(in);
  m.lights.load(in);
  m.lookfrom_walk.load(in);
  m.lookat_walk.load(in);
  observe(take(in));
}

render::Camera camera_from_pose(const DeskCameraPose& pose, double fovy_deg) {
  const double az = pose.azimuth_deg * kDegree, el = pose.elevation_deg * kDegree;
  const render::Vec3 f = forward(pose.azimuth_deg, pose.elevation_deg);
  const render::Vec3 up{-std::sin(el) * std::cos(az), -std::sin(el) * std::sin(az), std::cos(el)};
  const render::Vec3 z{-f[0], -f[1], -f[2]};  // the camera looks along its local -z
  const render::Vec3 x{up[1] * z[2] - up[2] * z[1], up[2] * z[0] - up[0] * z[2], up[0] * z[1] - up[1] * z[0]};
  render::Camera camera;
  camera.pos = lookfrom_of(pose);
  // Row-major; columns are the camera's x, y, z axes in world coordinates.
  camera.rot = {x[0], up[0], z[0], x[1], up[1], z[1], x[2], up[2], z[2]};
  camera.fovy_deg = fovy_deg;
  camera.znear = DeskNoise::kZnear;
  camera.zfar = DeskNoise::kZfar;
  return camera;
}

}  // namespace dn::envs::desk
