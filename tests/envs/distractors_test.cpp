#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/videoio.hpp>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "envs/distractors/camera_jitter.h"
#include "envs/distractors/video_background.h"
#include "envs/distractors/video_source.h"
#include "envs/reacher/reacher.h"
#include "envs/registry.h"

using namespace dn::envs;
namespace fs = std::filesystem;

namespace {

// A fresh directory under the system temp dir, removed at scope exit.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name) : path(fs::temp_directory_path() / ("denoise_test_" + name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

// A lossless video of constant gray frames with the given values, one value per frame.
void write_constant_video(const fs::path& file, const std::vector<int>& values) {
  cv::VideoWriter writer(file.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 25, cv::Size(32, 32), true);
  REQUIRE(writer.isOpened());
  for (int v : values) writer.write(cv::Mat(32, 32, CV_8UC3, cv::Scalar(v, v, v)));
}

dn_status status_of_make(const std::string& id, const EnvParams& params) {
  try {
    make_env(id, 0, params);
  } catch (const dn::Error& e) {
    return e.status();
  }
  return DN_OK;
}

}  // namespace

TEST_CASE("background masks, pixel by pixel, for both rules") {
  const int levels[] = {0, 100, 101, 255};
  std::vector<uint8_t> rgb, gray;
  for (int r : levels)
    for (int g : levels)
      for (int b : levels) {
        rgb.insert(rgb.end(), {static_cast<uint8_t>(r), static_cast<uint8_t>(g), static_cast<uint8_t>(b)});
        gray.push_back(7);
      }
  const int n = static_cast<int>(gray.size());
  for (BackgroundMask rule : {BackgroundMask::BlueStrictlyGreatest, BackgroundMask::BlueAmongGreatest}) {
    std::vector<uint8_t> out = rgb;
    replace_background(out.data(), gray.data(), n, 1, rule);
    for (int i = 0; i < n; ++i) {
      const int r = rgb[3 * i], g = rgb[3 * i + 1], b = rgb[3 * i + 2];
      const bool selected = rule == BackgroundMask::BlueStrictlyGreatest ? (b > r && b > g) : (b >= r && b >= g);
      CAPTURE(r);
      CAPTURE(g);
      CAPTURE(b);
      if (selected) {
        CHECK(out[3 * i] == 7);
        CHECK(out[3 * i + 1] == 7);
        CHECK(out[3 * i + 2] == 7);
      } else {
        CHECK(out[3 * i] == r);
        CHECK(out[3 * i + 1] == g);
        CHECK(out[3 * i + 2] == b);
      }
    }
  }
  // Grey (R = G = B) is background only under the walker's rule.
  CHECK_FALSE(is_background(52, 52, 52, BackgroundMask::BlueStrictlyGreatest));
  CHECK(is_background(52, 52, 52, BackgroundMask::BlueAmongGreatest));
  CHECK(is_background(48, 44, 147, BackgroundMask::BlueStrictlyGreatest));  // the reacher floor
}

TEST_CASE("sensor patch: rows and columns 8..23 of a 64x64 frame") {
  std::vector<uint8_t> frame(64 * 64, 0);
  for (int y = 8; y < 24; ++y)
    for (int x = 8; x < 24; ++x) frame[y * 64 + x] = 200;
  CHECK(sensor_patch_mean(frame.data(), 64, 64) == 200.0);
  frame[7 * 64 + 8] = 255;  // outside the patch
  frame[24 * 64 + 24] = 255;
  CHECK(sensor_patch_mean(frame.data(), 64, 64) == 200.0);
  frame[8 * 64 + 8] = 0;
  CHECK(sensor_patch_mean(frame.data(), 64, 64) == doctest::Approx(200.0 - 200.0 / 256));
}

TEST_CASE("video background: replaces the floor, leaves the arm, changes every step") {
  auto clean = make_env("reacher_easy_noiseless", 21);
  auto video = make_env("reacher_easy_video_background", 21);
  std::vector<uint8_t> a(clean->observation_size()), b(video->observation_size()), previous;
  clean->reset(a.data(), a.size());
  video->reset(b.data(), b.size());
  const float action[2] = {0.7f, -0.4f};
  int replaced_total = 0, kept_total = 0, changed_background = 0;
  for (int step = 0; step < 20; ++step) {
    int replaced = 0, kept = 0;
    for (size_t i = 0; i < a.size(); i += 3) {
      if (is_background(a[i], a[i + 1], a[i + 2], BackgroundMask::BlueStrictlyGreatest)) {
        CHECK((b[i] == b[i + 1] && b[i + 1] == b[i + 2]));  // a gray video pixel
        ++replaced;
      } else {
        CHECK((b[i] == a[i] && b[i + 1] == a[i + 1] && b[i + 2] == a[i + 2]));  // agent pixels untouched
        ++kept;
      }
    }
    replaced_total += replaced;
    kept_total += kept;
    if (!previous.empty() && previous != b) ++changed_background;
    previous = b;
    clean->step(action, 2, a.data(), a.size());
    video->step(action, 2, b.data(), b.size());
  }
  CHECK(replaced_total > 20 * 64 * 64 * 8 / 10);  // most of the frame is floor
  CHECK(kept_total > 20 * 20);                     // the arm, walls and target stay
  CHECK(changed_background >= 18);
}

TEST_CASE("noiseless twin: equals the noiseless env's frame in the same state, for every distractor") {
  const float actions[3][2] = {{0.7f, -0.4f}, {-1.0f, 0.3f}, {0.2f, 0.9f}};
  for (const char* task : {"reacher_easy", "cheetah_run"}) {
    auto clean = make_env(std::string(task) + "_noiseless", 33);
    std::vector<uint8_t> a(clean->observation_size()), b(a.size()), twin(a.size());
    clean->reset(a.data(), a.size());
    for (const char* variant : {"_video_background", "_video_background_noisy_sensor", "_video_background_camera_jitter"}) {
      CAPTURE(variant);
      auto reference = make_env(std::string(task) + "_noiseless", 33);
      auto noisy = make_env(std::string(task) + variant, 33);
      const int action_dim = noisy->info().action_dim;
      std::vector<float> act(static_cast<size_t>(action_dim));
      CHECK_THROWS_AS(noisy->render_noiseless(twin.data(), twin.size()), dn::Error);  // before a reset
      reference->reset(a.data(), a.size());
      noisy->reset(b.data(), b.size());
      for (int step = 0; step < 12; ++step) {
        noisy->render_noiseless(twin.data(), twin.size());
        CHECK(twin == a);
        CHECK(twin != b);  // the distractors changed the observation
        for (int i = 0; i < action_dim; ++i) act[static_cast<size_t>(i)] = actions[step % 3][i % 2];
        reference->step(act.data(), act.size(), a.data(), a.size());
        noisy->step(act.data(), act.size(), b.data(), b.size());
      }
    }
  }
  // It draws no randomness: an env that renders its twin at every step continues with the same bytes.
  auto plain = make_env("reacher_easy_video_background_camera_jitter", 5);
  auto probed = make_env("reacher_easy_video_background_camera_jitter", 5);
  std::vector<uint8_t> x(plain->observation_size()), y(x.size()), t(x.size());
  plain->reset(x.data(), x.size());
  probed->reset(y.data(), y.size());
  const float act[2] = {0.5f, 0.5f};
  for (int step = 0; step < 10; ++step) {
    probed->render_noiseless(t.data(), t.size());
    plain->step(act, 2, x.data(), x.size());
    probed->step(act, 2, y.data(), y.size());
    CHECK(x == y);
  }
  std::vector<uint8_t> small(10);
  CHECK_THROWS_AS(probed->render_noiseless(small.data(), small.size()), dn::Error);
  auto desk = make_env("desk_tv_green_hue_noisy", 1);
  std::vector<uint8_t> d(desk->observation_size());
  desk->reset(d.data(), d.size());
  CHECK_THROWS_AS(desk->render_noiseless(d.data(), d.size()), dn::Error);
}

TEST_CASE("video background: frame index advances per control step and is not reset between episodes") {
  auto env = make_env("reacher_easy_video_background", 4);
  REQUIRE(env->info().noise_state_dim == 2);
  CHECK(env->noise_state_names()[0] == "background/frame_index");
  env->reset(nullptr, 0);
  double s[2];
  env->noise_state(s, 2);
  const int start = static_cast<int>(s[0]);
  const float action[2] = {0, 0};
  for (int i = 0; i < 499; ++i) env->step(action, 2, nullptr, 0);
  env->noise_state(s, 2);
  CHECK(static_cast<int>(s[0]) == (start + 998) % 1000);
  env->step(action, 2, nullptr, 0);  // the last agent step: only its first control step advances
  env->noise_state(s, 2);
  CHECK(static_cast<int>(s[0]) == (start + 999) % 1000);
  env->reset(nullptr, 0);
  env->noise_state(s, 2);
  CHECK(static_cast<int>(s[0]) == (start + 999) % 1000);
}

TEST_CASE("video background: same seed gives identical bytes, another seed differs") {
  auto run = [](uint64_t seed) {
    auto env = make_env("reacher_easy_video_background_camera_jitter", seed);
    std::vector<uint8_t> obs(env->observation_size()), all;
    env->reset(obs.data(), obs.size());
    dn::Rng rng(seed);
    for (int i = 0; i < 30; ++i) {
      const float a[2] = {static_cast<float>(rng.uniform(-1, 1)), static_cast<float>(rng.uniform(-1, 1))};
      env->step(a, 2, obs.data(), obs.size());
      all.insert(all.end(), obs.begin(), obs.end());
    }
    return all;
  };
  CHECK(run(8) == run(8));
  CHECK(run(8) != run(9));
}

TEST_CASE("noisy sensor: offsets and rewards for known patch values") {
  TempDir dir("sensor");
  write_constant_video(dir.path / "bright.avi", std::vector<int>(50, 255));
  EnvParams params;
  params.video_dir = dir.path.string();
  params.video_frames = 50;
  auto env = make_env("reacher_easy_video_background_noisy_sensor", 0, params);
  REQUIRE(env->info().noise_state_dim == 3);
  env->reset(nullptr, 0);
  double s[3];
  env->noise_state(s, 3);
  CHECK(s[1] == doctest::Approx(255).epsilon(0.01));
  CHECK(s[2] == doctest::Approx(0.06 * (s[1] / 255 - 0.5)));  // +0.03 m
  auto& reacher = dynamic_cast<ReacherEasy&>(env->task());
  const double q1 = 0.2, q2 = 0.5;
  const double fx = 0.12 * std::cos(q1) + 0.12 * std::cos(q1 + q2), fy = 0.12 * std::sin(q1) + 0.12 * std::sin(q1 + q2);
  const float zero[2] = {0, 0};
  // True distance 0.045 m is inside 0.06; the bright sensor reads 0.045 + 0.03 = 0.075: no reward.
  reacher.physics().set_configuration(q1, q2, fx + 0.045, fy);
  CHECK(env->step(zero, 2, nullptr, 0).reward == 0.0);
  // True distance 0.025 m reads 0.055: rewarded on both control steps.
  reacher.physics().set_configuration(q1, q2, fx + 0.025, fy);
  CHECK(env->step(zero, 2, nullptr, 0).reward == 2.0);

  TempDir dark_dir("sensor_dark");
  write_constant_video(dark_dir.path / "dark.avi", std::vector<int>(50, 0));
  params.video_dir = dark_dir.path.string();
  auto dark = make_env("reacher_easy_video_background_noisy_sensor", 0, params);
  dark->reset(nullptr, 0);
  dark->noise_state(s, 3);
  CHECK(s[2] == doctest::Approx(-0.03).epsilon(0.01));
  // The dark sensor reads 0.03 m less: a finger 0.08 m away is rewarded.
  auto& dark_reacher = dynamic_cast<ReacherEasy&>(dark->task());
  dark_reacher.physics().set_configuration(q1, q2, fx + 0.08, fy);
  CHECK(dark->step(zero, 2, nullptr, 0).reward == 2.0);
}

TEST_CASE("camera jitter: bounded, smooth, reproducible per seed") {
  SmoothRandomWalk walk(SmoothRandomWalkConfig{}, dn::Rng(3)), twin(SmoothRandomWalkConfig{}, dn::Rng(3)),
      other(SmoothRandomWalkConfig{}, dn::Rng(4));
  walk.reset();
  twin.reset();
  other.reset();
  double max_offset = 0, max_step = 0, sum_abs = 0;
  bool differs = false;
  auto last = walk.offset_pixels();
  for (int i = 0; i < 20000; ++i) {
    walk.step();
    twin.step();
    other.step();
    const auto o = walk.offset_pixels();
    CHECK(o == twin.offset_pixels());
    differs = differs || o != other.offset_pixels();
    max_offset = std::max(max_offset, std::hypot(o[0], o[1]));
    max_step = std::max(max_step, std::hypot(o[0] - last[0], o[1] - last[1]));
    sum_abs += std::hypot(o[0], o[1]);
    last = o;
  }
  MESSAGE("jitter: max offset " << max_offset << " px, max step " << max_step << " px, mean " << sum_abs / 20000);
  CHECK(differs);
  CHECK(max_offset < 25.0);    // the pull keeps |p| near 0.075, i.e. 9 px
  CHECK(sum_abs / 20000 > 2.0);  // it does move
  CHECK(max_step < 2.0);       // smooth: well under a pixel per step on average, never a jump
}

TEST_CASE("camera jitter: translation with a black border") {
  std::vector<uint8_t> rgb(8 * 8 * 3, 200);
  translate_frame(rgb.data(), 8, 8, 2.0, 0.0);
  CHECK(rgb[0] == 0);               // column 0 came from outside
  CHECK(rgb[(0 * 8 + 1) * 3] == 0);
  CHECK(rgb[(0 * 8 + 2) * 3] == 200);
  CHECK(rgb[(7 * 8 + 7) * 3] == 200);
}

TEST_CASE("video source errors: missing, empty and unreadable sources fail at creation") {
  EnvParams params;
  params.video_dir = "/nonexistent/denoise/videos";
  CHECK(status_of_make("reacher_easy_video_background", params) == DN_ENOTFOUND);
  try {
    make_env("reacher_easy_video_background", 0, params);
  } catch (const dn::Error& e) {
    CHECK(std::string(e.what()).find("/nonexistent/denoise/videos") != std::string::npos);
  }
  TempDir empty("empty");
  params.video_dir = empty.path.string();
  CHECK(status_of_make("reacher_easy_video_background", params) == DN_ENOTFOUND);
  TempDir broken("broken");
  std::ofstream(broken.path / "garbage.avi") << "this is not a video";
  params.video_dir = broken.path.string();
  CHECK(status_of_make("reacher_easy_video_background", params) == DN_EIO);
  // The noiseless variant never reads videos.
  CHECK(status_of_make("reacher_easy_noiseless", params) == DN_OK);
}

TEST_CASE("video source: short videos are cycled in reshuffled order up to the frame count") {
  TempDir dir("cycle");
  write_constant_video(dir.path / "a.avi", {10, 20, 30});
  write_constant_video(dir.path / "b.avi", {200, 210});
  VideoSourceConfig config;
  config.directory = dir.path.string();
  config.total_frames = 12;
  dn::Rng rng(5);
  NaturalVideo video(config, rng);
  REQUIRE(video.size() == 12);
  std::vector<int> values;
  for (int i = 0; i < video.size(); ++i) values.push_back(video.frame(i)[0]);
  // Every pass plays each file from its start: runs of 10,20,30 and 200,210 in some order.
  int runs_a = 0, runs_b = 0;
  for (size_t i = 0; i < values.size(); ++i) {
    if (std::abs(values[i] - 10) <= 2) {
      ++runs_a;
      if (i + 1 < values.size()) CHECK(std::abs(values[i + 1] - 20) <= 2);
    }
    if (std::abs(values[i] - 200) <= 2) ++runs_b;
  }
  CHECK(runs_a >= 2);
  CHECK(runs_b >= 2);
}

TEST_CASE("video source: a damaged file decodes what it can or fails with DN_EIO, never anything else") {
  TempDir dir("damaged");
  const fs::path whole = dir.path / "whole.avi";
  std::vector<int> values(120);  // enough frames that most cuts fall among them, not in the header
  for (size_t i = 0; i < values.size(); ++i) values[i] = static_cast<int>(i * 2);
  write_constant_video(whole, values);
  std::string bytes;
  {
    std::ifstream in(whole, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  REQUIRE(bytes.size() > 512);
  const auto decoded = dn::envs::read_video_frames(whole.string(), 16, 16, true, 200);
  CHECK(decoded->frames.size() == 120);
  // Cut at every 1/16 of the file, and with header bytes overwritten: frames of the promised size or DN_EIO.
  int failures = 0, partial = 0;
  for (int variant = 0; variant < 32; ++variant) {
    std::string damaged = bytes;
    if (variant < 16) {
      damaged.resize(bytes.size() * static_cast<size_t>(variant) / 16);
    } else {
      for (size_t i = 8 + static_cast<size_t>(variant - 16) * 4; i < std::min<size_t>(damaged.size(), 400); i += 16)
        damaged[i] = static_cast<char>(0xff);
    }
    const fs::path file = dir.path / ("damaged-" + std::to_string(variant) + ".avi");
    std::ofstream(file, std::ios::binary) << damaged;
    try {
      const auto video = dn::envs::read_video_frames(file.string(), 16, 16, variant % 2 == 0, 200);
      CHECK(!video->frames.empty());
      CHECK(video->frames.size() <= 120);
      for (const auto& f : video->frames) CHECK(f.size() == size_t{16} * 16 * (variant % 2 == 0 ? 1 : 3));
      partial += video->frames.size() < 120;
    } catch (const dn::Error& e) {
      CHECK(e.status() == DN_EIO);
      CHECK(std::string(e.what()).find(file.string()) != std::string::npos);
      ++failures;
    }
  }
  CHECK(failures >= 1);  // the empty cut at least
  CHECK(partial >= 1);   // a cut inside the frames keeps the ones before it
}

TEST_CASE("other image sizes: every DMC id at 84 and 100, its distractors with it; the desk and bad sizes refused") {
  for (const int size : {84, 100}) {
    CAPTURE(size);
    EnvParams params;
    params.image_size = size;
    // The video background at this size: gray video pixels where the noiseless twin shows floor, the
    // agent's pixels untouched (the same rule as at 64).
    auto clean = make_env("cheetah_run_noiseless", 8, params);
    auto video = make_env("cheetah_run_video_background", 8, params);
    CHECK(clean->info().obs_height == size);
    CHECK(clean->info().obs_width == size);
    REQUIRE(video->observation_size() == static_cast<size_t>(size * size * 3));
    std::vector<uint8_t> a(clean->observation_size()), b(video->observation_size());
    clean->reset(a.data(), a.size());
    video->reset(b.data(), b.size());
    int replaced = 0, kept = 0;
    for (size_t i = 0; i < a.size(); i += 3) {
      if (is_background(a[i], a[i + 1], a[i + 2], BackgroundMask::BlueStrictlyGreatest)) {
        replaced += b[i] == b[i + 1] && b[i + 1] == b[i + 2];
      } else {
        CHECK((b[i] == a[i] && b[i + 1] == a[i + 1] && b[i + 2] == a[i + 2]));
        ++kept;
      }
    }
    CHECK(replaced > size * size / 2);
    CHECK(kept > size * size / 20);
    // The camera jitter moves the same fraction of the frame as at 64: the same walk, scaled pixels.
    EnvParams at64;
    auto small = make_env("reacher_easy_video_background_camera_jitter", 3, at64);
    auto large = make_env("reacher_easy_video_background_camera_jitter", 3, params);
    std::vector<uint8_t> s(small->observation_size()), l(large->observation_size());
    small->reset(s.data(), s.size());
    large->reset(l.data(), l.size());
    const float action[2] = {0.3f, -0.2f};
    for (int k = 0; k < 5; ++k) {
      small->step(action, 2, s.data(), s.size());
      large->step(action, 2, l.data(), l.size());
    }
    const auto names = small->noise_state_names();
    std::vector<double> ns(names.size()), nl(names.size());
    small->noise_state(ns.data(), ns.size());
    large->noise_state(nl.data(), nl.size());
    for (size_t i = 0; i < names.size(); ++i) {
      CAPTURE(names[i]);
      if (names[i].rfind("jitter/", 0) == 0) {
        CHECK(std::fabs(ns[i]) > 0.01);
        CHECK(nl[i] == doctest::Approx(ns[i] * size / 64.0));
      }
    }
    // Every DMC id renders at this size.
    for (const auto& e : registered_envs()) {
      if (e.id.rfind("desk", 0) == 0) continue;
      CAPTURE(e.id);
      auto env = make_env(e.id, 1, params);
      std::vector<uint8_t> frame(env->observation_size());
      CHECK(frame.size() == static_cast<size_t>(size * size * 3));
      env->reset(frame.data(), frame.size());
    }
  }
  EnvParams bad;
  bad.image_size = 84;
  CHECK_THROWS_WITH_AS(make_env("desk_tv_green_hue_noisy", 1, bad), doctest::Contains("the desk renders 96x96 only"), dn::Error);
  bad.image_size = 8;
  CHECK_THROWS_WITH_AS(make_env("reacher_easy", 1, bad), doctest::Contains("image_size is 8"), dn::Error);
}
