// Tests of the OSMesa renderer against the MuJoCo look it imitates (envs.md §1.4, §4.7, §7).
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdlib>
#include <thread>
#include <vector>

#include "envs/render/renderer.h"
#include "lib/core/error.h"

namespace {

using namespace dn::render;

// Camera orientations (columns = camera x, y, z in world; the camera looks along its -z).
constexpr Mat3 kLookDown = kIdentity;                  // image up = +y, right = +x
constexpr Mat3 kLookUp = {1, 0, 0, 0, -1, 0, 0, 0, -1};
constexpr Mat3 kLookAlongY = {1, 0, 0, 0, 0, -1, 0, 1, 0};  // horizontal, image up = +z

struct Rgb {
  int r, g, b;
};

Rgb pixel(const std::vector<uint8_t>& image, int width, int x, int y) {
  const uint8_t* p = &image[(static_cast<size_t>(y) * width + x) * 3];
  return {p[0], p[1], p[2]};
}

void check_near(Rgb actual, Rgb expected, int tolerance) {
  CAPTURE(actual.r);
  CAPTURE(actual.g);
  CAPTURE(actual.b);
  CHECK(std::abs(actual.r - expected.r) <= tolerance);
  CHECK(std::abs(actual.g - expected.g) <= tolerance);
  CHECK(std::abs(actual.b - expected.b) <= tolerance);
}

std::vector<uint8_t> render(Renderer& renderer, const Scene& scene, const Camera& camera) {
  std::vector<uint8_t> image(static_cast<size_t>(renderer.width()) * renderer.height() * 3);
  renderer.render(scene, camera, image.data());
  return image;
}

Camera camera_at(Vec3 pos, Mat3 rot) {
  Camera camera;
  camera.pos = pos;
  camera.rot = rot;
  return camera;
}

Scene sky_without_dots() {
  Scene scene;
  scene.skybox.mark_probability = 0;
  return scene;
}

Geom sphere(Vec3 pos, double radius, std::array<float, 4> rgba) {
  Geom geom;
  geom.shape = Shape::Sphere;
  geom.size = {radius, 0, 0};
  geom.pos = pos;
  geom.material.rgba = rgba;
  return geom;
}

Geom checker_plane(double half_size, Checker checker) {
  Geom geom;
  geom.shape = Shape::Plane;
  geom.size = {half_size, half_size, 1};
  geom.material.textured = true;
  geom.material.rgba = {1, 1, 1, 1};
  geom.material.specular = 0;
  geom.material.checker = checker;
  return geom;
}

// A scene with every shape, lights and sky dots, for the byte-equality tests.
Scene busy_scene() {
  Scene scene;
  scene.geoms.push_back(checker_plane(2, Checker{}));
  scene.geoms.push_back(sphere({0.3, 0.2, 0.2}, 0.2, {0.6f, 0.3f, 0.3f, 1}));
  Geom capsule;
  capsule.shape = Shape::Capsule;
  capsule.size = {0.05, 0.3, 0};
  capsule.pos = {-0.4, 0, 0.3};
  capsule.material.rgba = {0.7f, 0.5f, 0.3f, 1};
  scene.geoms.push_back(capsule);
  Geom box;
  box.shape = Shape::Box;
  box.size = {0.1, 0.2, 0.1};
  box.pos = {0, -0.5, 0.1};
  box.material.rgba = {0.3f, 0.5f, 0.7f, 1};
  scene.geoms.push_back(box);
  Geom cylinder = capsule;
  cylinder.shape = Shape::Cylinder;
  cylinder.pos = {0.5, -0.5, 0.3};
  scene.geoms.push_back(cylinder);
  scene.lights.push_back(Light{});
  return scene;
}

const Camera kBusyCamera = camera_at({0, -2.5, 1.2}, {1, 0, 0, 0, 0.4472, -0.8944, 0, 0.8944, 0.4472});

}  // namespace

TEST_CASE("the gradient skybox matches MuJoCo's formula at the zenith, horizon and nadir") {
  Renderer renderer(64, 64);
  const Scene scene = sky_without_dots();
  check_near(pixel(render(renderer, scene, camera_at({0, 0, 0}, kLookUp)), 64, 32, 32), {102, 153, 204}, 2);
  check_near(pixel(render(renderer, scene, camera_at({0, 0, 0}, kLookDown)), 64, 32, 32), {0, 0, 0}, 2);
  const auto horizontal = render(renderer, scene, camera_at({0, 0, 0}, kLookAlongY));
  for (int x : {0, 32, 63}) check_near(pixel(horizontal, 64, x, 32), {51, 76, 102}, 2);
  // Rows above the horizon are brighter (row 0 is the top of the image).
  CHECK(pixel(horizontal, 64, 32, 0).b > pixel(horizontal, 64, 32, 32).b + 20);
  CHECK(pixel(horizontal, 64, 32, 63).b < pixel(horizontal, 64, 32, 32).b - 20);
}

TEST_CASE("the skybox has random dots of mark_rgb, fixed by mark_seed") {
  Renderer renderer(128, 128, 1);
  Scene scene;
  scene.skybox.mark_rgb = {1, 1, 1};
  const Camera up = camera_at({0, 0, 0}, kLookUp);
  const auto image = render(renderer, scene, up);
  int white = 0;
  for (size_t i = 0; i < image.size(); i += 3) white += image[i] == 255 && image[i + 1] == 255;
  // About 1% of the sky's texels; a 45-degree view at 128 px samples each texel about once.
  CHECK(white > 30);
  CHECK(white < 600);
  CHECK(render(renderer, scene, up) == image);
  scene.skybox.mark_seed = 7;
  CHECK(render(renderer, scene, up) != image);
}

TEST_CASE("a red sphere in front of the camera fills the centre and leaves the corners to the sky") {
  Renderer renderer(64, 64);
  Scene scene = sky_without_dots();
  const Camera camera = camera_at({0, -3, 0}, kLookAlongY);
  const auto empty = render(renderer, scene, camera);
  scene.geoms.push_back(sphere({0, 0, 0}, 0.4, {1, 0, 0, 1}));
  const auto image = render(renderer, scene, camera);
  const Rgb centre = pixel(image, 64, 32, 32);
  CHECK(centre.r > 150);
  CHECK(centre.r > 3 * centre.g);
  CHECK(centre.r > 3 * centre.b);
  for (auto [x, y] : {std::pair{0, 0}, {63, 0}, {0, 63}, {63, 63}}) {
    const Rgb corner = pixel(image, 64, x, y), sky = pixel(empty, 64, x, y);
    CHECK(corner.r == sky.r);
    CHECK(corner.g == sky.g);
    CHECK(corner.b == sky.b);
  }
}

TEST_CASE("a checker plane seen top-down: rgb2 where floor(x) + floor(y) is even, rgb1 where odd") {
  Renderer renderer(64, 64);
  Scene scene = sky_without_dots();
  scene.geoms.push_back(checker_plane(2, {{0.8f, 0.1f, 0.1f}, {0.1f, 0.1f, 0.8f}, {0.5f, 0.5f, 0.5f}, 1.0}));
  // From 3 m up the view spans +-1.24 m, so each quadrant shows one 1 m square.
  const auto image = render(renderer, scene, camera_at({0, 0, 3}, kLookDown));
  const Rgb plus_plus = pixel(image, 64, 48, 16), plus_minus = pixel(image, 64, 48, 48);
  const Rgb minus_plus = pixel(image, 64, 16, 16), minus_minus = pixel(image, 64, 16, 48);
  CHECK(plus_plus.b > 2 * plus_plus.r);        // (+x, +y): rgb2
  CHECK(minus_minus.b > 2 * minus_minus.r);    // (-x, -y): rgb2
  CHECK(plus_minus.r > 2 * plus_minus.b);      // (+x, -y): rgb1
  CHECK(minus_plus.r > 2 * minus_plus.b);      // (-x, +y): rgb1
}

TEST_CASE("a textured floor shows texel * (min(1, headlight) + spot light), like MuJoCo's light passes") {
  Renderer renderer(64, 64);
  Scene scene = sky_without_dots();
  scene.geoms.push_back(checker_plane(2, {{0.2f, 0.2f, 0.2f}, {0.2f, 0.2f, 0.2f}, {0.2f, 0.2f, 0.2f}, 1.0}));
  const Camera camera = camera_at({0, 0, 1}, kLookDown);
  // Headlight alone: 0.4 + 0.8 saturates at 1, so the raw texel (51) shows.
  check_near(pixel(render(renderer, scene, camera), 64, 32, 32), {51, 51, 51}, 2);
  Light spot;
  spot.pos = {0, 0, 2};
  spot.diffuse = {0.5f, 0.5f, 0.5f};
  spot.specular = {0, 0, 0};
  scene.lights.push_back(spot);
  check_near(pixel(render(renderer, scene, camera), 64, 32, 32), {76, 76, 76}, 2);
}

TEST_CASE("a reflective plane mirrors the geoms above it, dimmed by its reflectance") {
  Renderer renderer(64, 64);
  Scene scene = sky_without_dots();
  Geom floor;
  floor.shape = Shape::Plane;
  floor.size = {5, 5, 1};
  floor.material.rgba = {0, 0, 0, 1};  // black, so only the reflection shows
  floor.material.specular = 0;
  scene.geoms.push_back(floor);
  scene.geoms.push_back(sphere({0, 0, 0.5}, 0.3, {1, 0, 0, 1}));
  // The mirror image at z = -0.5 is seen atan(1 / 3) = 18.4 degrees below the view axis: row 58.
  const Camera camera = camera_at({0, -3, 0.5}, kLookAlongY);
  const Rgb unreflected = pixel(render(renderer, scene, camera), 64, 32, 57);
  CHECK(unreflected.r < 5);
  scene.geoms[0].material.reflectance = 0.5f;
  const Rgb reflected = pixel(render(renderer, scene, camera), 64, 32, 57);
  CHECK(reflected.r > 40);
  CHECK(reflected.r > 4 * reflected.g);
  CHECK(reflected.r < 160);  // dimmed: the sphere itself is about 200 to 255 red
}

TEST_CASE("row 0 is the top of the image") {
  Renderer renderer(64, 64);
  Scene scene = sky_without_dots();
  scene.geoms.push_back(sphere({0, 0.5, 0}, 0.2, {1, 1, 1, 1}));
  const auto image = render(renderer, scene, camera_at({0, 0, 3}, kLookDown));  // image up = +y
  // From 3 m up the view spans +-1.24 m: y = 0.5 is row 32 - 0.5 / 1.24 * 32 = 19; the nadir sky is black.
  CHECK(pixel(image, 64, 32, 19).r > 100);
  CHECK(pixel(image, 64, 32, 45).r < 10);
}

TEST_CASE("under directional lights alone the coarse meshes draw what the gridded ones draw, within 1 of 255") {
  // Solid shapes, each tessellated for per-vertex spot lighting when a positional light is on: a floor
  // and a big box (more than 100 framebuffer pixels across: it keeps its grid), a small box, a
  // cylinder and a capsule (one quad per face, one ring: the coarse meshes), with a specular highlight.
  Scene scene = sky_without_dots();
  Geom floor;
  floor.shape = Shape::Plane;
  floor.size = {3, 3, 0.1};
  floor.material.rgba = {0.6f, 0.6f, 0.6f, 1};
  scene.geoms.push_back(floor);
  const std::array<std::pair<Shape, Vec3>, 4> shapes = {std::pair{Shape::Box, Vec3{0.6, 0.3, 0.4}},
                                                        {Shape::Box, Vec3{0.08, 0.05, 0.1}},
                                                        {Shape::Cylinder, Vec3{0.1, 0.25, 0}},
                                                        {Shape::Capsule, Vec3{0.06, 0.2, 0}}};
  const std::array<Vec3, 4> places = {Vec3{-0.2, 0.6, 0.4}, {0.5, -0.5, 0.1}, {-0.7, -0.4, 0.25}, {0.7, 0.3, 0.4}};
  for (size_t i = 0; i < shapes.size(); ++i) {
    Geom geom;
    geom.shape = shapes[i].first;
    geom.size = shapes[i].second;
    geom.pos = places[i];
    geom.rot = {0.8, -0.6, 0, 0.6, 0.8, 0, 0, 0, 1};  // turned 37 degrees about z
    geom.material.rgba = {0.7f, 0.5f, 0.3f, 1};
    geom.material.specular = 0.8f;
    scene.geoms.push_back(geom);
  }
  Light sun;
  sun.directional = true;
  sun.dir = {0.3, 0.4, -0.866};
  scene.lights.push_back(sun);

  // A spot light of zero colour adds no light, but it makes the renderer grid every shape.
  Scene gridded = scene;
  Light dark;
  dark.ambient = dark.diffuse = dark.specular = {0, 0, 0};
  gridded.lights.push_back(dark);

  Renderer renderer(96, 96);
  const auto coarse = render(renderer, scene, kBusyCamera);
  const auto reference = render(renderer, gridded, kBusyCamera);
  int largest = 0;
  double total = 0;
  for (size_t i = 0; i < coarse.size(); ++i) {
    const int d = std::abs(coarse[i] - reference[i]);
    largest = std::max(largest, d);
    total += d;
  }
  CHECK(largest <= 1);
  CHECK(total / static_cast<double>(coarse.size()) < 0.05);
  // The shapes are in view and lit: the picture is not the floor alone.
  Scene floor_only = scene;
  floor_only.geoms.resize(1);
  CHECK(render(renderer, floor_only, kBusyCamera) != coarse);
}

TEST_CASE("rendering is deterministic: same bytes every time, in every Renderer, interleaved or not") {
  const Scene scene = busy_scene();
  const Scene other = sky_without_dots();
  Renderer first(64, 64);
  const auto reference = render(first, scene, kBusyCamera);
  CHECK(render(first, scene, kBusyCamera) == reference);

  Renderer second(64, 64);
  CHECK(render(second, scene, kBusyCamera) == reference);

  // Interleaving two Renderers (each makes its own context current) changes nothing.
  Renderer third(64, 64);
  for (int i = 0; i < 3; ++i) {
    render(third, other, camera_at({0, 0, 0}, kLookUp));
    CHECK(render(first, scene, kBusyCamera) == reference);
    render(third, other, camera_at({0, 0, 0}, kLookUp));
    CHECK(render(second, scene, kBusyCamera) == reference);
  }
}

TEST_CASE("one Renderer per thread renders the same bytes as the main thread") {
  const Scene scene = busy_scene();
  Renderer main_renderer(64, 64);
  const auto reference = render(main_renderer, scene, kBusyCamera);
  std::vector<std::vector<uint8_t>> results(2);
  std::vector<std::thread> threads;
  for (auto& result : results) {
    threads.emplace_back([&scene, &result] {
      Renderer renderer(64, 64);
      for (int i = 0; i < 5; ++i) result = render(renderer, scene, kBusyCamera);
    });
  }
  for (auto& thread : threads) thread.join();
  for (const auto& result : results) CHECK(result == reference);
}

TEST_CASE("bad arguments throw dn::Error with DN_EINVAL") {
  const auto status_of = [](auto&& call) {
    try {
      call();
    } catch (const dn::Error& e) {
      return e.status();
    }
    return dn_status{DN_OK};
  };
  CHECK(status_of([] { Renderer(0, 64); }) == DN_EINVAL);
  CHECK(status_of([] { Renderer(64, 64, 0); }) == DN_EINVAL);
  Renderer renderer(16, 8, 2);
  CHECK(renderer.width() == 16);
  CHECK(renderer.height() == 8);
  CHECK(status_of([&] { renderer.render(Scene{}, Camera{}, nullptr); }) == DN_EINVAL);
  Camera bad;
  bad.znear = 0;
  std::vector<uint8_t> image(16 * 8 * 3);
  CHECK(status_of([&] { renderer.render(Scene{}, bad, image.data()); }) == DN_EINVAL);
  // A non-square image works too.
  CHECK_NOTHROW(renderer.render(busy_scene(), kBusyCamera, image.data()));
}

TEST_CASE("a 64x64 frame (128x128 supersampled) renders at interactive speed") {
  Renderer renderer(64, 64);
  const Scene scene = busy_scene();
  std::vector<uint8_t> image(64 * 64 * 3);
  for (int i = 0; i < 20; ++i) renderer.render(scene, kBusyCamera, image.data());
  constexpr int kFrames = 200;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < kFrames; ++i) renderer.render(scene, kBusyCamera, image.data());
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count() / kFrames;
  MESSAGE("ms per 64x64 frame: " << ms);
  // Speed is measured by `denoise bench env` (about 0.6-1.7 ms a frame); this only catches a renderer that
  // fell off a cliff (a per-frame context rebuild is 100+ ms). 6.5 ms was seen on 2 cores at load 8.
  CHECK(ms < 50.0);
}
