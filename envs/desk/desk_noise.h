// The desk's distractors (RoboDesk-with-TV, Denoised MDP distractors='all'; algorithm.md §5.2, envs.md
// §5.10): the TV showing two rolling natural colour videos whose green hue follows the noisy button
// reading, the button sensor's correlated noise, three swinging and flickering lights, and the smooth
// 3-D random walk of the camera. They live in the scene (not as pixel layers), so the desk task owns one
// DeskNoise and asks it, after every physics sub-step block, for the TV texture, the lights and the camera.
// With `enabled = false` (the _noiseless id) every process is held at its noise-free value: no TV video
// (black screen hued only by the true button reading), no sensor noise, fixed lights (diffuse 0.3,
// headlight 0.4), the base camera.
//
// Every process has its own random stream, split off the constructor's rng, so the processes do not
// disturb one another; the official code also splits one seed into per-manager streams.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "envs/distractors/video_source.h"
#include "envs/render/scene.h"

namespace dn::envs::desk {

struct DeskNoiseConfig {
  bool enabled = true;
  // Colour; width/height (60 x 60), grayscale (false) and nearest (true) are set by DeskNoise. The
  // directory and total_frames (1000, the start-frame range) are the user's.
  VideoSourceConfig video;
};

// The camera as MuJoCo's free camera: lookat point plus azimuth/elevation (degrees) and distance.
struct DeskCameraPose {
  render::Vec3 lookat{0, 0, 0};
  double azimuth_deg = 90, elevation_deg = -60, distance = 1.8;
};

// The button sensor's noise (ButtonManager, noise scale 1): noise = 0.295 c + 0.0125 N(0, 1) with the
// AR(1) process c_t = alpha c_{t-1} + (1 - alpha) N(0, 1), alpha = sqrt(0.96), c_0 ~ N(0, 1). Its
// stationary variance is 0.295^2 (1 - alpha) / (1 + alpha) + 0.0125^2.
class ButtonSensorNoise {
 public:
  static constexpr double kAlpha = 0.97979589711327124;  // sqrt(0.96)
  static constexpr double kCorrelatedScale = 0.295;
  static constexpr double kWhiteScale = 0.0125;

  explicit ButtonSensorNoise(Rng rng) : rng_(rng) {}
  void reset();  // c_0 ~ N(0, 1), then the noise
  void step();   // c advances, then a fresh noise
  double noise() const { return noise_; }
  double correlated() const { return c_; }
  void save(std::vector<uint64_t>& out) const;
  void load(const uint64_t*& in);

 private:
  Rng rng_;
  double c_ = 0, noise_ = 0;
};

// The three environment lights (EnvLightManager, swing and flicker scale 1). Light i starts at the
// directional light kInitialPos[i] of the scene; its swing angle (N(0, 1) at reset, + clip(N(mu_i,
// mu_i / 2), 0, 0.8) per sub-step, kept in [0, 2 pi)) moves it to p0_xy + r_i (sin, cos), z fixed,
// shining at the origin; its diffuse brightness is clip(N(0.3 sin(phi_i + t w_i) - 0.15, 0.15), 0, 1)
// * |p0|^2 / |p|^2, phi_i ~ N(0, 1) at reset, t = sub-steps since reset, drawn at reset and every step.
class DeskLights {
 public:
  static constexpr int kCount = 3;
  static constexpr std::array<render::Vec3, kCount> kInitialPos{{{-1, -1, 1}, {1, -1, 1}, {0, 1, 1}}};
  static const std::array<double, kCount> kSwingRadius;     // 0.5, 1/sqrt(2), 1
  static const std::array<double, kCount> kMeanSpeed;       // (sqrt(5), 1, 1/sqrt(3)) / 30 rad per sub-step
  static const std::array<double, kCount> kFlickerFrequency;  // (1, sqrt(8), sqrt(28)) / 15 rad per sub-step
  static constexpr double kMaxSpeed = 0.8, kFlickerMagnitude = 0.3, kFlickerOffset = -0.15, kFlickerStd = 0.15;

  explicit DeskLights(Rng rng) : rng_(rng) {}
  void reset();
  void step();
  double angle(int i) const { return angle_[i]; }
  double brightness(int i) const { return brightness_[i]; }
  render::Vec3 position(int i) const;
  render::Vec3 direction(int i) const;  // -position / |position|
  long steps() const { return t_; }
  void save(std::vector<uint64_t>& out) const;
  void load(const uint64_t*& in);

 private:
  void draw_brightness();
  Rng rng_;
  long t_ = 0;
  std::array<double, kCount> angle_{}, phase_{}, brightness_{};
};

class DeskNoise {
 public:
  static constexpr int kTvHeight = 60, kTvWidth = 120;  // two 60x60 sources side by side
  static constexpr int kTvSource = 60;
  static constexpr int kTvFace = 120;  // the cube-texture face: kTvHeight rows doubled (INTER_NEAREST)
  static constexpr int kLights = DeskLights::kCount;
  static constexpr double kContrast = 20, kSharpen = 0.5;
  static constexpr double kHueGain = 0.75;
  static constexpr double kReadingScale = 0.005;   // reading = -q / 0.005: 1 at the 5 mm travel
  static constexpr double kLookfromScale = 0.3, kLookatScale = 0.65;
  // MuJoCo's clip planes for the desk scene: znear 0.1 and zfar 50 times the model extent 6.887.
  static constexpr double kZnear = 0.6887, kZfar = 344.35, kFovyDeg = 45;

  // rng is this env's own stream for the desk distractors; the two TV videos are chosen from it here.
  // Throws like NaturalVideo (DN_ENOTFOUND, DN_EIO) if enabled and the videos cannot be read.
  DeskNoise(const DeskNoiseConfig& config, Rng rng);
  ~DeskNoise();
  DeskNoise(const DeskNoise&) = delete;
  DeskNoise& operator=(const DeskNoise&) = delete;

  // Episode start: roll 0, random frame indices, c_0 ~ N(0,1), light angles/phases, camera walk reset.
  // Call observe() afterwards (reading and TV are not recomputed here).
  void reset();
  // One env sub-step (each of the action-repeat control steps): advance every process once, then
  // recompute the button reading from `light_joint_qpos` (the green button light joint's position;
  // pressed is < -0.00453) and re-hue the TV.
  void step(double light_joint_qpos);
  // Recompute the reading and TV for the current joint position without advancing time (after reset).
  void observe(double light_joint_qpos);

  bool enabled() const;
  // reading = -light_joint_qpos / 0.005 + noise (noise 0 when disabled).
  double button_reading() const { return reading_; }
  // The displayed TV image, kTvHeight x kTvWidth RGB, row-major HWC, after contrast, sharpen, roll, hue.
  const std::vector<uint8_t>& tv_image() const { return tv_; }
  // The same image with its rows doubled (INTER_NEAREST to 120 x 120), as RoboDesk writes it into the
  // TV's cube-texture face 3: give it to the TV screen's render::Material::image (120 x 120, face 3).
  const std::vector<uint8_t>& tv_texture() const { return tv_texture_; }
  // mean(tv green) / 255, the reward's TV term.
  double tv_green_mean() const;
  // The three environment lights (directional; positions, directions, diffuse after flicker; specular
  // 0.3): `out` is replaced by them. The scene's headlight is set (brightness b = 0.9 with the
  // distractors, 0.4 without: ambient 0.25 b, diffuse b, specular 0.8 b + 0.18).
  void lights(std::vector<render::Light>& out, render::Scene& scene) const;
  // lights(scene.lights, scene).
  void apply_lighting(render::Scene& scene) const { lights(scene.lights, scene); }
  // Light overlay alpha of the green button's light from the reading: clip((reading-0.12)*6+0.4, -1, 1).
  // Positive: the coloured overlay's alpha; negative: minus the grey neg-overlay's alpha.
  double light_overlay_alpha() const;
  // The base pose (lookat (0, 0.535, 1.1), distance 1.8, azimuth 90, elevation -60), its lookfrom and
  // lookat shifted by the walks (times 0.3 and 0.65) when enabled, then the RD-TV offsets: elevation
  // +13, distance +1.15, lookat + (0.875, 0.4, 0.875).
  DeskCameraPose camera_pose() const;
  // camera_from_pose(camera_pose(), 45) with the clip planes above.
  render::Camera camera() const;

  // Empty when disabled. Otherwise: tv/roll, tv/frame0, tv/frame1, sensor/offset, sensor/corr,
  // light{0,1,2}/angle and /brightness, camera/lookfrom_{x,y,z} and camera/lookat_{x,y,z} (the
  // walks' world offsets before the pose offsets): 17 values.
  std::vector<std::string> noise_state_names() const;
  void noise_state(double* out) const;
  int noise_state_dim() const;
  // Every random stream and process state plus the last joint position; load_state recomputes the
  // reading and TV. Load only into a DeskNoise built with the same config and rng.
  void save_state(std::vector<uint64_t>& out) const;
  void load_state(const uint64_t*& in);

  // The TV's per-frame filter (RD-TV RandomVideoSource): contrast change 20, out = saturate(f in +
  // 127 (1 - f)) with f = 131 (c + 127) / (127 (131 - c)), then cv::filter2D with the sharpen kernel
  // [[0, -s, 0], [-s, 1 + 4 s, -s], [0, -s, 0]], s = 0.5 (reflect-101 border). RGB, w x h.
  static void filter_tv_frame(const uint8_t* in, int width, int height, uint8_t* out);
  // The hue shift in place on an RGB image: w = clip(reading * 0.75, 0, 1), G = round(G (1 - w) + 255 w)
  // (half to even, as numpy), R and B unchanged.
  static void apply_hue(uint8_t* rgb, int pixels, double reading);

 private:
  void compose_tv();
  struct Impl;
  std::unique_ptr<Impl> impl_;
  double reading_ = 0;
  std::vector<uint8_t> tv_;
  std::vector<uint8_t> tv_texture_;
};

// The desk camera as a render::Camera (MuJoCo free camera convention: azimuth about +z from +x,
// elevation negative looking down): forward = (cos el cos az, cos el sin az, sin el), position =
// lookat - distance forward, image up = (-sin el cos az, -sin el sin az, cos el). Clip planes
// DeskNoise::kZnear / kZfar.
render::Camera camera_from_pose(const DeskCameraPose& pose, double fovy_deg);

}  // namespace dn::envs::desk
