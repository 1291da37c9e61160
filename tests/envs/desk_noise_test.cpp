// Tests of the desk distractors (envs/desk/desk_noise.h: algorithm.md §5.2, envs.md §5.10), the desk
// image post-step (desk_image.h), the 3-D smooth random walk and the renderer's image textures.
#include <doctest/doctest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "envs/desk/desk_image.h"
#include "envs/desk/desk_noise.h"
#include "envs/distractors/camera_jitter.h"
#include "envs/distractors/video_source.h"
#include "envs/render/renderer.h"

using namespace dn::envs;
using namespace dn::envs::desk;
namespace fs = std::filesystem;

namespace {

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() / ("denoise_desk_noise_" + name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

// RGB of pixel (x, y) of frame f in the test videos (static: every frame is frame 0).
std::array<uint8_t, 3> pattern(int x, int y, int f) {
  return {static_cast<uint8_t>((x * 4 + f * 7) % 256), static_cast<uint8_t>((y * 4 + 30) % 256),
          static_cast<uint8_t>((x * 2 + y * 3 + f * 11) % 256)};
}

// A lossless 60x60 colour video of `frames` frames.
void write_pattern_video(const fs::path& file, int frames, bool static_frames) {
  cv::VideoWriter writer(file.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 25,
                         cv::Size(60, 60), true);
  REQUIRE(writer.isOpened());
  for (int f = 0; f < frames; ++f) {
    cv::Mat bgr(60, 60, CV_8UC3);
    for (int y = 0; y < 60; ++y)
      for (int x = 0; x < 60; ++x) {
        const auto rgb = pattern(x, y, static_frames ? 0 : f);
        bgr.at<cv::Vec3b>(y, x) = {rgb[2], rgb[1], rgb[0]};
      }
    writer.write(bgr);
  }
}

constexpr int kFrames = 20;

DeskNoiseConfig video_config(const fs::path& dir) {
  DeskNoiseConfig config;
  config.video.directory = dir.string();
  config.video.total_frames = kFrames;
  return config;
}

DeskNoiseConfig disabled_config() {
  DeskNoiseConfig config;
  config.enabled = false;
  config.video.directory = "/nonexistent/never/read";  // no video is read when disabled
  return config;
}

std::vector<double> noise_state(const DeskNoise& noise) {
  std::vector<double> s(static_cast<size_t>(noise.noise_state_dim()));
  noise.noise_state(s.data());
  return s;
}

// One snapshot of everything a DeskNoise shows.
struct Snapshot {
  std::vector<uint8_t> tv;
  std::vector<double> state;
  double reading;
  bool operator==(const Snapshot&) const = default;
};

Snapshot snapshot(const DeskNoise& noise) { return {noise.tv_image(), noise_state(noise), noise.button_reading()}; }

// The light joint position of a scripted press: up, then pressed for a while, then released.
double scripted_qpos(int t) { return (t / 25) % 2 == 0 ? 0.0 : -0.0049; }

}  // namespace

TEST_CASE("desk sensor noise: AR(1) correlated part and white part with the spec's constants") {
  const double alpha = std::sqrt(0.96);
  CHECK(ButtonSensorNoise::kAlpha == doctest::Approx(alpha).epsilon(1e-15));
  // c_0 ~ N(0, 1) at every reset.
  ButtonSensorNoise noise{dn::Rng(5)};
  double sum = 0, sum_sq = 0;
  constexpr int kResets = 20000;
  for (int i = 0; i < kResets; ++i) {
    noise.reset();
    sum += noise.correlated();
    sum_sq += noise.correlated() * noise.correlated();
  }
  CHECK(std::abs(sum / kResets) < 0.03);                  // SE 0.007
  CHECK(sum_sq / kResets == doctest::Approx(1.0).epsilon(0.05));  // SE 0.01

  // Stationary moments: var c = (1 - a) / (1 + a), var noise = 0.295^2 var c + 0.0125^2,
  // lag-1 autocorrelation of c = a, of the noise 0.295^2 a var c / var noise.
  const double var_c = (1 - alpha) / (1 + alpha);
  const double var_noise = 0.295 * 0.295 * var_c + 0.0125 * 0.0125;
  const double rho_noise = 0.295 * 0.295 * alpha * var_c / var_noise;
  noise.reset();
  for (int i = 0; i < 3000; ++i) noise.step();  // a^3000 ~ 1e-27: c_0 forgotten
  constexpr int kSteps = 400000;
  std::vector<double> c(kSteps), n(kSteps);
  for (int i = 0; i < kSteps; ++i) {
    noise.step();
    c[i] = noise.correlated();
    n[i] = noise.noise();
    // The noise is the stated mix of c and white noise: its white part is bounded by a few 0.0125.
    REQUIRE(std::abs(n[i] - 0.295 * c[i]) < 0.0125 * 7);
  }
  const auto moments = [](const std::vector<double>& x, double& mean, double& var, double& rho) {
    const size_t m = x.size();
    mean = 0;
    for (double v : x) mean += v;
    mean /= static_cast<double>(m);
    double s0 = 0, s1 = 0;
    for (size_t i = 0; i < m; ++i) {
      s0 += (x[i] - mean) * (x[i] - mean);
      if (i + 1 < m) s1 += (x[i] - mean) * (x[i + 1] - mean);
    }
    var = s0 / static_cast<double>(m);
    rho = s1 / s0;
  };
  double mean_c, var_c_hat, rho_c, mean_n, var_n_hat, rho_n;
  moments(c, mean_c, var_c_hat, rho_c);
  moments(n, mean_n, var_n_hat, rho_n);
  MESSAGE("c: mean " << mean_c << " var " << var_c_hat << " (expected " << var_c << ") rho " << rho_c
                     << "; noise: var " << var_n_hat << " (expected " << var_noise << ") rho " << rho_n << " (expected "
                     << rho_noise << ")");
  // Relative standard error of an AR(1) variance estimate: sqrt(2 (1 + a^2) / ((1 - a^2) N)) = 1.6%.
  CHECK(var_c_hat == doctest::Approx(var_c).epsilon(0.07));
  CHECK(var_n_hat == doctest::Approx(var_noise).epsilon(0.07));
  CHECK(std::abs(mean_c) < 0.005);        // SE of the mean: sqrt(var_c (1 + a) / (1 - a) / N) = 0.0016
  CHECK(std::abs(rho_c - alpha) < 0.002);  // SE sqrt((1 - a^2) / N) = 0.0003
  CHECK(std::abs(rho_n - rho_noise) < 0.02);
  CHECK(rho_noise == doctest::Approx(0.833).epsilon(0.002));
}

TEST_CASE("desk noise disabled: exact reading, black TV hued by the true reading, fixed lights and camera") {
  DeskNoise noise(disabled_config(), dn::Rng(1));
  CHECK_FALSE(noise.enabled());
  CHECK(noise.noise_state_dim() == 0);
  CHECK(noise.noise_state_names().empty());
  noise.reset();
  noise.observe(0.0);
  CHECK(noise.button_reading() == 0.0);
  for (uint8_t v : noise.tv_image()) CHECK(v == 0);
  CHECK(noise.tv_green_mean() == 0.0);
  for (int t = 0; t < 40; ++t) {
    const double q = -0.0001 * t;
    noise.step(q);
    CHECK(noise.button_reading() == -q / 0.005);
  }
  noise.observe(-0.003);  // reading 0.6, w = 0.45, G = round(255 * 0.45) = round(114.75) = 115
  CHECK(noise.button_reading() == doctest::Approx(0.6).epsilon(1e-12));
  for (size_t i = 0; i < noise.tv_image().size(); ++i) CHECK(noise.tv_image()[i] == (i % 3 == 1 ? 115 : 0));
  CHECK(noise.tv_green_mean() == doctest::Approx(115.0 / 255));
  CHECK(noise.light_overlay_alpha() == 1.0);  // (0.6 - 0.12) * 6 + 0.4 clipped
  noise.observe(0.0);
  CHECK(noise.light_overlay_alpha() == doctest::Approx(-0.32));  // the dimmed grey overlay at rest
  noise.observe(-0.003);

  // The RD-TV camera of envs.md §5.9: lookat (0.875, 0.935, 1.975), distance 2.95, azimuth 90,
  // elevation -47, position (0.875, -1.0769, 4.1325).
  const DeskCameraPose pose = noise.camera_pose();
  CHECK(pose.lookat[0] == doctest::Approx(0.875));
  CHECK(pose.lookat[1] == doctest::Approx(0.935));
  CHECK(pose.lookat[2] == doctest::Approx(1.975));
  CHECK(pose.distance == doctest::Approx(2.95));
  CHECK(pose.azimuth_deg == doctest::Approx(90));
  CHECK(pose.elevation_deg == doctest::Approx(-47));
  const dn::render::Camera camera = noise.camera();
  CHECK(camera.pos[0] == doctest::Approx(0.875).epsilon(1e-4));
  CHECK(camera.pos[1] == doctest::Approx(-1.0769).epsilon(1e-4));
  CHECK(camera.pos[2] == doctest::Approx(4.1325).epsilon(1e-4));
  CHECK(camera.fovy_deg == 45);
  CHECK(camera.znear == doctest::Approx(0.6887));

  dn::render::Scene scene;
  std::vector<dn::render::Light> lights;
  noise.lights(lights, scene);
  REQUIRE(lights.size() == 3);
  CHECK(scene.headlight_diffuse[0] == doctest::Approx(0.4));
  CHECK(scene.headlight_ambient[0] == doctest::Approx(0.1));
  CHECK(scene.headlight_specular[0] == doctest::Approx(0.5));
  const double inv3 = 1 / std::sqrt(3.0);
  CHECK(lights[0].directional);
  CHECK(lights[0].dir[0] == doctest::Approx(inv3));
  CHECK(lights[0].dir[1] == doctest::Approx(inv3));
  CHECK(lights[0].dir[2] == doctest::Approx(-inv3));
  CHECK(lights[2].dir[1] == doctest::Approx(-1 / std::sqrt(2.0)));
  for (const auto& light : lights) CHECK(light.diffuse[0] == doctest::Approx(0.3));
}

TEST_CASE("desk TV: filter, roll by one column per sub-step, frame +1, hue on G only") {
  TempDir dir("roll");
  write_pattern_video(dir.path / "static.avi", kFrames, true);
  DeskNoise noise(video_config(dir.path), dn::Rng(3));
  REQUIRE(noise.noise_state_dim() == 17);
  const auto names = noise.noise_state_names();
  REQUIRE(names.size() == 17);
  CHECK(names[0] == "tv/roll");
  CHECK(names[3] == "sensor/offset");
  CHECK(names[5] == "light0/angle");
  CHECK(names[16] == "camera/lookat_z");
  noise.reset();
  noise.observe(0.0);

  // At roll 0 both halves show the filtered source frame (the static pattern) in R and B.
  std::vector<uint8_t> source(60 * 60 * 3), filtered(60 * 60 * 3);
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 60; ++x) {
      const auto rgb = pattern(x, y, 0);
      std::copy(rgb.begin(), rgb.end(), &source[(y * 60 + x) * 3]);
    }
  DeskNoise::filter_tv_frame(source.data(), 60, 60, filtered.data());
  const auto& tv0 = noise.tv_image();
  REQUIRE(tv0.size() == 60 * 120 * 3);
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 120; ++x)
      for (int c : {0, 2}) REQUIRE(tv0[(y * 120 + x) * 3 + c] == filtered[(y * 60 + x % 60) * 3 + c]);

  auto previous = noise.tv_image();
  auto state = noise_state(noise);
  for (int t = 1; t <= 130; ++t) {
    noise.step(0.0);
    const auto& tv = noise.tv_image();
    // np.roll by one more column: new[:, (x + 1) % 120] = old[:, x] (R and B; G carries the hue).
    for (int y = 0; y < 60; ++y)
      for (int x = 0; x < 120; ++x)
        for (int c : {0, 2}) REQUIRE(tv[(y * 120 + (x + 1) % 120) * 3 + c] == previous[(y * 120 + x) * 3 + c]);
    const auto s = noise_state(noise);
    CHECK(s[0] == t % 120);
    CHECK(s[1] == static_cast<int>(state[1] + 1) % kFrames);
    CHECK(s[2] == static_cast<int>(state[2] + 1) % kFrames);
    // The texture face: rows doubled.
    for (int y = 0; y < 120; ++y)
      REQUIRE(std::equal(&tv[(y / 2) * 360], &tv[(y / 2) * 360] + 360, &noise.tv_texture()[y * 360]));
    previous = tv;
    state = s;
  }

  // Hue: a reading >= 4/3 turns G to 255 and leaves R and B; the reading at the same state is the
  // only input that changes.
  const auto unhued_rb = noise.tv_image();
  noise.observe(-0.01);  // reading 2 + noise (|noise| < 0.2)
  CHECK(noise.button_reading() > 1.5);
  for (size_t i = 0; i < unhued_rb.size(); ++i) {
    if (i % 3 == 1) REQUIRE(noise.tv_image()[i] == 255);
    else REQUIRE(noise.tv_image()[i] == unhued_rb[i]);
  }
  CHECK(noise.tv_green_mean() == 1.0);
  CHECK(noise.light_overlay_alpha() == 1.0);
}

TEST_CASE("desk TV hue and filter formulas on known pixels") {
  dn::Rng rng(8);
  std::vector<uint8_t> image(500 * 3);
  for (auto& v : image) v = static_cast<uint8_t>(rng.below(256));
  auto same = image;
  DeskNoise::apply_hue(same.data(), 500, 0.0);
  CHECK(same == image);
  DeskNoise::apply_hue(same.data(), 500, -3.0);  // negative readings clip to w = 0
  CHECK(same == image);
  auto full = image;
  DeskNoise::apply_hue(full.data(), 500, 4.0 / 3 + 1e-9);
  for (size_t i = 0; i < full.size(); ++i) CHECK(full[i] == (i % 3 == 1 ? 255 : image[i]));
  auto half = image;
  DeskNoise::apply_hue(half.data(), 500, 0.5);  // w = 0.375
  for (size_t i = 1; i < half.size(); i += 3) CHECK(half[i] == std::nearbyint(image[i] * 0.625 + 255 * 0.375));
  uint8_t tie[3] = {0, 2, 0};  // 2 * 0.5 + 255 * 0.5 = 128.5 -> 128 (half to even, as numpy)
  DeskNoise::apply_hue(tie, 1, 2.0 / 3);
  CHECK(tie[1] == 128);

  // Contrast 20: f = 131 * 147 / (127 * 111) = 1.36603, out = f v + 127 (1 - f). A flat image stays
  // flat under the sharpen kernel (its weights sum to 1).
  const double f = 131.0 * 147 / (127.0 * 111);
  CHECK(f == doctest::Approx(1.36604).epsilon(1e-5));
  for (int v : {0, 40, 127, 200, 230}) {
    std::vector<uint8_t> flat(8 * 8 * 3, static_cast<uint8_t>(v)), out(8 * 8 * 3);
    DeskNoise::filter_tv_frame(flat.data(), 8, 8, out.data());
    const double expected = std::clamp(std::round(f * v + 127 * (1 - f)), 0.0, 255.0);
    CAPTURE(v);
    for (uint8_t o : out) CHECK(o == expected);
  }
  // One bright pixel (200) on 100: contrast gives 227 and 90 (226.72, 89.60); the sharpen kernel
  // then gives the centre 3 * 227 - 0.5 * 4 * 90 = 501 -> 255, its 4 neighbours 3 * 90 - 0.5 * (227 +
  // 3 * 90) = 21.5 -> 22, the diagonals and the rest 90.
  std::vector<uint8_t> dot(9 * 9 * 3, 100), out(9 * 9 * 3);
  for (int c = 0; c < 3; ++c) dot[(4 * 9 + 4) * 3 + c] = 200;
  DeskNoise::filter_tv_frame(dot.data(), 9, 9, out.data());
  const auto at = [&](int x, int y) { return static_cast<int>(out[(y * 9 + x) * 3 + 1]); };
  CHECK(at(4, 4) == 255);
  CHECK(at(3, 4) == 22);
  CHECK(at(4, 5) == 22);
  CHECK(at(3, 3) == 90);
  CHECK(at(0, 0) == 90);
}

TEST_CASE("desk noise: reproducible per seed, another seed differs, save/load continues identically") {
  TempDir dir("seed");
  write_pattern_video(dir.path / "moving.avi", kFrames, false);
  const auto run = [&](uint64_t seed, int steps) {
    DeskNoise noise(video_config(dir.path), dn::Rng(seed));
    noise.reset();
    noise.observe(0.0);
    std::vector<Snapshot> out{snapshot(noise)};
    for (int t = 0; t < steps; ++t) {
      noise.step(scripted_qpos(t));
      out.push_back(snapshot(noise));
    }
    return out;
  };
  const auto a = run(42, 100), b = run(42, 100), c = run(43, 100);
  CHECK(a == b);
  int differing = 0;
  for (size_t t = 0; t < a.size(); ++t) differing += a[t].state != c[t].state && a[t].tv != c[t].tv;
  CHECK(differing > 90);
  // The TV shows the video: the content changes from step to step.
  int changed = 0;
  for (size_t t = 1; t < a.size(); ++t) changed += a[t].tv != a[t - 1].tv;
  CHECK(changed == 100);

  // Save after 30 steps (mid-episode), continue 70; a fresh DeskNoise loading the state continues
  // the same way, and so does the first one rewound.
  DeskNoise noise(video_config(dir.path), dn::Rng(42));
  noise.reset();
  noise.observe(0.0);
  for (int t = 0; t < 30; ++t) noise.step(scripted_qpos(t));
  std::vector<uint64_t> saved;
  noise.save_state(saved);
  std::vector<Snapshot> continued;
  for (int t = 30; t < 100; ++t) {
    noise.step(scripted_qpos(t));
    continued.push_back(snapshot(noise));
  }
  noise.reset();  // a new episode, too, continues identically after loading
  noise.observe(0.0);
  continued.push_back(snapshot(noise));
  for (int t = 0; t < 10; ++t) {
    noise.step(scripted_qpos(t));
    continued.push_back(snapshot(noise));
  }
  CHECK(std::equal(continued.begin(), continued.begin() + 70, a.begin() + 31));

  for (DeskNoise* target : {new DeskNoise(video_config(dir.path), dn::Rng(42)), &noise}) {
    const uint64_t* in = saved.data();
    target->load_state(in);
    CHECK(in == saved.data() + saved.size());
    CHECK(snapshot(*target) == a[30]);
    std::vector<Snapshot> replay;
    for (int t = 30; t < 100; ++t) {
      target->step(scripted_qpos(t));
      replay.push_back(snapshot(*target));
    }
    target->reset();
    target->observe(0.0);
    replay.push_back(snapshot(*target));
    for (int t = 0; t < 10; ++t) {
      target->step(scripted_qpos(t));
      replay.push_back(snapshot(*target));
    }
    CHECK(replay == continued);
    if (target != &noise) delete target;
  }

  // A state of the wrong shape is refused, not misread.
  std::vector<uint64_t> bad = saved;
  bad[dn::Rng::kSavedWords] = 500;  // the roll
  const uint64_t* in = bad.data();
  CHECK_THROWS_AS(noise.load_state(in), dn::Error);
}

TEST_CASE("desk lights: on their swing circles, shining at the origin, brightness flickers in range") {
  DeskLights lights{dn::Rng(17)};
  lights.reset();
  std::array<double, 3> previous{};
  for (int i = 0; i < 3; ++i) previous[i] = lights.angle(i);
  std::array<double, 3> sum_speed{}, min_b{1e9, 1e9, 1e9}, max_b{}, sum_b{};
  int zeros = 0;
  constexpr int kSteps = 20000;
  for (int t = 0; t < kSteps; ++t) {
    lights.step();
    for (int i = 0; i < 3; ++i) {
      const auto p = lights.position(i), p0 = DeskLights::kInitialPos[i];
      CHECK(std::hypot(p[0] - p0[0], p[1] - p0[1]) == doctest::Approx(DeskLights::kSwingRadius[i]).epsilon(1e-12));
      CHECK(p[2] == p0[2]);
      const auto d = lights.direction(i);
      const double n = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
      CHECK(d[0] == doctest::Approx(-p[0] / n));
      CHECK(d[2] == doctest::Approx(-p[2] / n));
      const double a = lights.angle(i);
      REQUIRE(a >= 0);
      REQUIRE(a < 2 * std::numbers::pi);
      double speed = a - previous[i];
      if (speed < 0) speed += 2 * std::numbers::pi;
      REQUIRE(speed >= 0);
      REQUIRE(speed <= 0.8 + 1e-12);
      sum_speed[i] += speed;
      previous[i] = a;
      // brightness = clip(flicker, 0, 1) * |p0|^2 / |p|^2
      const double ratio = (p0[0] * p0[0] + p0[1] * p0[1] + p0[2] * p0[2]) / (n * n);
      const double b = lights.brightness(i);
      REQUIRE(b >= 0);
      REQUIRE(b <= ratio + 1e-12);
      zeros += b == 0;
      min_b[i] = std::min(min_b[i], b);
      max_b[i] = std::max(max_b[i], b);
      sum_b[i] += b;
    }
  }
  CHECK(lights.steps() == kSteps);
  for (int i = 0; i < 3; ++i) {
    // Mean speed: N(mu, mu / 2) is clipped at 0 with probability 2%, so the mean stays within 1% of mu.
    CHECK(sum_speed[i] / kSteps == doctest::Approx(DeskLights::kMeanSpeed[i]).epsilon(0.02));
    CHECK(min_b[i] == 0.0);
    CHECK(max_b[i] > 0.3);
  }
  // The flicker mean 0.3 sin(.) - 0.15 is mostly negative: P(clip to 0) = E Phi(1 - 2 sin) = 0.69.
  CHECK(zeros > kSteps * 3 * 0.62);
  CHECK(zeros < kSteps * 3 * 0.76);
  MESSAGE("light mean brightness " << sum_b[0] / kSteps << " " << sum_b[1] / kSteps << " " << sum_b[2] / kSteps);

  // DeskNoise hands the same lights to the scene, with the 0.9 headlight.
  TempDir dir("lights");
  write_pattern_video(dir.path / "static.avi", kFrames, true);
  DeskNoise noise(video_config(dir.path), dn::Rng(5));
  noise.reset();
  noise.observe(0.0);
  for (int t = 0; t < 7; ++t) noise.step(0.0);
  dn::render::Scene scene;
  noise.apply_lighting(scene);
  REQUIRE(scene.lights.size() == 3);
  CHECK(scene.headlight_diffuse[1] == doctest::Approx(0.9));
  CHECK(scene.headlight_ambient[1] == doctest::Approx(0.225));
  CHECK(scene.headlight_specular[1] == doctest::Approx(0.9));
  const auto s = noise_state(noise);
  for (int i = 0; i < 3; ++i) {
    CHECK(scene.lights[i].diffuse[0] == doctest::Approx(s[6 + 2 * i]).epsilon(1e-6));
    const double a = s[5 + 2 * i];
    CHECK(scene.lights[i].pos[0] == doctest::Approx(DeskLights::kInitialPos[i][0] + DeskLights::kSwingRadius[i] * std::sin(a)));
    CHECK(scene.lights[i].pos[1] == doctest::Approx(DeskLights::kInitialPos[i][1] + DeskLights::kSwingRadius[i] * std::cos(a)));
  }
}

TEST_CASE("smooth random walk: the 2-D walk is the original algorithm; the 3-D walk is bounded and smooth") {
  // A direct transcription of Denoised MDP's SmoothRandomWalker (envs.md §5.1) for d = 2 and d = 3.
  for (int dim : {2, 3}) {
    dn::Rng reference_rng(99);
    std::vector<double> p(dim), v(dim), a(dim);
    for (auto& x : p) x = reference_rng.normal() * 0.075 / std::sqrt(static_cast<double>(dim));
    for (auto& x : v) x = reference_rng.normal() * 0.005;
    SmoothRandomWalkConfig config;
    SmoothRandomWalk walk2(config, dn::Rng(99));
    SmoothRandomWalk3 walk3(config, dn::Rng(99));
    walk2.reset();
    walk3.reset();
    double max_norm = 0, sum_norm = 0, max_step = 0;
    for (int t = 0; t < 20000; ++t) {
      double n = 0;
      for (double x : p) n += x * x;
      n = std::sqrt(n);
      for (auto& x : a) x = reference_rng.normal() * 0.005;
      if (n >= 0.075)
        for (int i = 0; i < dim; ++i) a[i] = -0.1 * p[i];
      double moved = 0;
      for (int i = 0; i < dim; ++i) {
        v[i] = (v[i] + 0.5 * a[i]) * std::pow(0.9, 0.5);
        p[i] += 0.5 * v[i];
        moved += 0.25 * v[i] * v[i];
      }
      walk2.step();
      walk3.step();
      for (int i = 0; i < dim; ++i) {
        const double got = dim == 2 ? walk2.position()[i] : walk3.position()[i];
        REQUIRE(got == doctest::Approx(p[i]).epsilon(1e-12));
      }
      max_norm = std::max(max_norm, n);
      sum_norm += n;
      max_step = std::max(max_step, std::sqrt(moved));
    }
    MESSAGE("walk d=" << dim << ": max |p| " << max_norm << ", mean " << sum_norm / 20000 << ", max step " << max_step);
    CHECK(max_norm < 0.2);          // the pull keeps |p| near 0.075
    CHECK(sum_norm / 20000 > 0.02);  // it does move
    CHECK(max_step < 0.03);         // smooth: a step moves under half the pull radius
  }
}

TEST_CASE("desk camera: the walks shake lookfrom and lookat around the RD-TV pose") {
  TempDir dir("camera");
  write_pattern_video(dir.path / "static.avi", kFrames, true);
  DeskNoise noise(video_config(dir.path), dn::Rng(12));
  noise.reset();
  noise.observe(0.0);
  double max_lookat = 0, max_from = 0, sum = 0;
  for (int t = 0; t < 3000; ++t) {
    noise.step(0.0);
    const auto s = noise_state(noise);
    const double from = std::sqrt(s[11] * s[11] + s[12] * s[12] + s[13] * s[13]);
    const double at = std::sqrt(s[14] * s[14] + s[15] * s[15] + s[16] * s[16]);
    max_from = std::max(max_from, from);
    max_lookat = std::max(max_lookat, at);
    sum += at;
    // The pose: lookat = base + offset + 0.65 walk; the camera sits at lookfrom = base + 0.3 walk,
    // shifted back along the view by the extra distance.
    const DeskCameraPose pose = noise.camera_pose();
    CHECK(pose.lookat[0] == doctest::Approx(0.875 + s[14]).epsilon(1e-12));
    CHECK(pose.lookat[1] == doctest::Approx(0.935 + s[15]).epsilon(1e-12));
    CHECK(pose.lookat[2] == doctest::Approx(1.975 + s[16]).epsilon(1e-12));
    CHECK(std::abs(pose.elevation_deg + 47) < 10);
    CHECK(std::abs(pose.azimuth_deg - 90) < 10);
    // The walks' base-frame positions before the offsets: distance from lookfrom to lookat.
    const double dx = s[14] - s[11], dy = 0.9 + s[15] - s[12], dz = 1.1 - 2.658845726811989 + s[16] - s[13];
    CHECK(pose.distance == doctest::Approx(std::sqrt(dx * dx + dy * dy + dz * dz) + 1.15).epsilon(1e-9));
  }
  CHECK(max_from < 0.3 * 0.2);
  CHECK(max_lookat < 0.65 * 0.2);
  CHECK(sum / 3000 > 0.65 * 0.02);

  // camera_from_pose: orthonormal, looking along -z at the lookat point.
  const DeskCameraPose pose = noise.camera_pose();
  const auto camera = camera_from_pose(pose, 45);
  const auto& r = camera.rot;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double dot = 0;
      for (int k = 0; k < 3; ++k) dot += r[k * 3 + i] * r[k * 3 + j];
      CHECK(dot == doctest::Approx(i == j ? 1.0 : 0.0));
    }
  for (int k = 0; k < 3; ++k)
    CHECK(camera.pos[k] - pose.distance * r[k * 3 + 2] == doctest::Approx(pose.lookat[k]));
}

TEST_CASE("desk image: crop rows [39, 180) and PIL-style Lanczos to 96x96") {
  std::vector<uint8_t> in(180 * 180 * 3), out(96 * 96 * 3);
  // A flat image stays flat (normalised weights).
  std::fill(in.begin(), in.end(), uint8_t{77});
  crop_and_resize(in.data(), out.data());
  for (uint8_t v : out) REQUIRE(v == 77);
  // Rows above the crop never show: red rows 0..38 over blue.
  for (int y = 0; y < 180; ++y)
    for (int x = 0; x < 180; ++x) {
      uint8_t* p = &in[(y * 180 + x) * 3];
      p[0] = y < 39 ? 255 : 0;
      p[1] = 0;
      p[2] = y < 39 ? 0 : 255;
    }
  crop_and_resize(in.data(), out.data());
  for (size_t i = 0; i < out.size(); ++i) REQUIRE(out[i] == (i % 3 == 2 ? 255 : 0));
  // Row 39 is the first one kept.
  for (int x = 0; x < 180; ++x) in[(39 * 180 + x) * 3] = 255;
  crop_and_resize(in.data(), out.data());
  CHECK(out[0] > 0);

  // Geometry: a horizontal ramp v = 1.2 x is reproduced (Lanczos keeps linear functions) at the
  // output pixel centres (o + 0.5) * 180 / 96 - 0.5, away from the borders.
  for (int y = 0; y < 180; ++y)
    for (int x = 0; x < 180; ++x)
      for (int c = 0; c < 3; ++c) in[(y * 180 + x) * 3 + c] = static_cast<uint8_t>(std::lround(1.2 * x));
  crop_and_resize(in.data(), out.data());
  for (int y = 0; y < 96; y += 5)
    for (int o = 5; o < 91; ++o) {
      const double expected = 1.2 * ((o + 0.5) * 180.0 / 96 - 0.5);
      REQUIRE(std::abs(out[(y * 96 + o) * 3 + 1] - expected) <= 1.0);
    }
  // Shrinking antialiases: a 1-px checker (far above the new Nyquist rate) comes out near its mean.
  for (int y = 0; y < 180; ++y)
    for (int x = 0; x < 180; ++x)
      for (int c = 0; c < 3; ++c) in[(y * 180 + x) * 3 + c] = (x + y) % 2 ? 200 : 40;
  crop_and_resize(in.data(), out.data());
  for (int y = 4; y < 92; ++y)
    for (int x = 4; x < 92; ++x) REQUIRE(std::abs(out[(y * 96 + x) * 3] - 120) <= 12);
  CHECK_THROWS_AS(crop_and_resize(nullptr, out.data()), dn::Error);
}

TEST_CASE("renderer: an image texture on a box face shows its texels; the other faces are black") {
  using namespace dn::render;
  // 4x4 texels in 2x2 blocks (so that bilinear sampling is exact inside each block): top-left red,
  // top-right green, bottom-left blue, bottom-right white.
  std::array<std::array<uint8_t, 3>, 4> block_colour{{{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {255, 255, 255}}};
  std::vector<uint8_t> image(4 * 4 * 3);
  const auto paint = [&] {
    for (int row = 0; row < 4; ++row)
      for (int col = 0; col < 4; ++col)
        std::copy_n(block_colour[(row / 2) * 2 + col / 2].begin(), 3, &image[(row * 4 + col) * 3]);
  };
  paint();
  Scene scene;
  scene.skybox.mark_probability = 0;
  scene.headlight_ambient = {1, 1, 1};  // lit colour exactly rgba: the pixels are the texels
  scene.headlight_diffuse = {0, 0, 0};
  scene.headlight_specular = {0, 0, 0};
  Geom box;
  box.shape = Shape::Box;
  box.size = {1, 0.2, 1};
  box.material.rgba = {1, 1, 1, 1};
  box.material.specular = 0;
  box.material.image = image.data();
  box.material.image_width = 4;
  box.material.image_height = 4;
  box.material.image_face = 3;  // -y, facing a camera on the -y side
  scene.geoms.push_back(box);

  Renderer renderer(64, 64, 2);
  std::vector<uint8_t> pixels(64 * 64 * 3);
  const auto pixel = [&](int x, int y) {
    const uint8_t* p = &pixels[(y * 64 + x) * 3];
    return std::array<int, 3>{p[0], p[1], p[2]};
  };
  const auto near = [](std::array<int, 3> got, std::array<int, 3> want) {
    CAPTURE(got[0]);
    CAPTURE(got[1]);
    CAPTURE(got[2]);
    for (int c = 0; c < 3; ++c) CHECK(std::abs(got[c] - want[c]) <= 3);
  };
  // From -y looking along +y, image up = +z: x to the right. The face spans about +-16 px around
  // the centre; each block's pure (unblended) part covers 4 to 16 px from the centre.
  Camera front;
  front.pos = {0, -5, 0};
  front.rot = {1, 0, 0, 0, 0, -1, 0, 1, 0};
  renderer.render(scene, front, pixels.data());
  near(pixel(24, 24), {255, 0, 0});    // top left
  near(pixel(39, 24), {0, 255, 0});    // top right
  near(pixel(24, 39), {0, 0, 255});    // bottom left
  near(pixel(39, 39), {255, 255, 255});  // bottom right
  const auto sky = pixel(2, 2);
  CHECK(sky[2] > 100);  // the default gradient sky, not black

  // The image is re-read at every render.
  const std::vector<uint8_t> first = pixels;
  block_colour[0] = {0, 0, 255};  // top-left block now blue
  paint();
  renderer.render(scene, front, pixels.data());
  near(pixel(24, 24), {0, 0, 255});
  near(pixel(39, 39), {255, 255, 255});

  // The opposite (+y) face is black.
  Camera back;
  back.pos = {0, 5, 0};
  back.rot = {-1, 0, 0, 0, 0, 1, 0, 1, 0};  // x = -x, y = +z, z = +y: looks along -y
  renderer.render(scene, back, pixels.data());
  for (int x : {20, 32, 44}) near(pixel(x, 32), {0, 0, 0});

  // Lit like any material: half the light gives half the texel.
  scene.headlight_ambient = {0.5f, 0.5f, 0.5f};
  renderer.render(scene, front, pixels.data());
  near(pixel(39, 39), {128, 128, 128});

  // Drawing an image geom leaves no GL state behind: a plain scene renders the same bytes before and after.
  Scene plain;
  Geom plane;
  plane.shape = Shape::Plane;
  plane.size = {3, 3, 1};
  plane.pos = {0, 0, -1};
  plane.material.textured = true;
  plane.material.rgba = {1, 1, 1, 1};
  Geom ball;
  ball.shape = Shape::Sphere;
  ball.size = {0.5, 0, 0};
  ball.material.rgba = {0.2f, 0.7f, 0.3f, 1};
  Geom glass = box;
  glass.material.image = nullptr;
  glass.material.rgba = {0.9f, 0.2f, 0.2f, 0.5f};
  glass.pos = {1.5, 0, 0};
  plain.geoms = {plane, ball, glass};
  plain.lights.push_back(Light{});
  Renderer fresh(64, 64, 2), used(64, 64, 2);
  std::vector<uint8_t> a(64 * 64 * 3), b(64 * 64 * 3);
  fresh.render(plain, front, a.data());
  used.render(scene, front, b.data());
  used.render(plain, front, b.data());
  CHECK(a == b);

  // Misuse is refused.
  scene.geoms[0].shape = Shape::Sphere;
  CHECK_THROWS_AS(renderer.render(scene, front, pixels.data()), dn::Error);
  scene.geoms[0].shape = Shape::Box;
  scene.geoms[0].material.image_face = 6;
  CHECK_THROWS_AS(renderer.render(scene, front, pixels.data()), dn::Error);
}
