// A renderer-neutral description of what a camera sees: geoms with materials, lights, a skybox.
// Tasks build a Scene from their physics state each frame; the Renderer turns it into pixels.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace dn::render {

using Vec3 = std::array<double, 3>;
// Row-major 3x3 rotation: columns are the geom's (or camera's) local x, y, z axes in world coordinates.
using Mat3 = std::array<double, 9>;

inline constexpr Mat3 kIdentity = {1, 0, 0, 0, 1, 0, 0, 0, 1};

// A 2-D checker texture as MuJoCo's builtin="checker" mark="edge": squares of `square` metres aligned to
// integer multiples of `square` in the plane's local frame; square (i, j) is rgb2 if i + j is even,
// rgb1 otherwise; 1-texel edge lines of mark_rgb at the texture tile borders (every 2 squares).
struct Checker {
  std::array<float, 3> rgb1{0.1f, 0.1f, 0.1f};
  std::array<float, 3> rgb2{0.2f, 0.2f, 0.2f};
  std::array<float, 3> mark_rgb{0.1f, 0.1f, 0.1f};
  double square = 1.0;
  bool operator==(const Checker&) const = default;
};

struct Material {
  std::array<float, 4> rgba{0.5f, 0.5f, 0.5f, 1.0f};
  float specular = 0.5f;     // MuJoCo material specular
  float shininess = 0.5f;    // MuJoCo material shininess (GL exponent = 128 * shininess)
  float reflectance = 0.0f;  // planar mirror reflection strength (may be ignored by the renderer)
  bool textured = false;     // if true, `checker` modulates the colour (rgba is then white)
  Checker checker;
  // An RGB image texture on a box (MuJoCo's cube texture with one face filled, the others black):
  // image_width x image_height texels, 3 bytes each, row-major, row 0 at the top. It covers face
  // `image_face` (MuJoCo's cube face order: 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z, in the box's frame)
  // upright and unmirrored as seen from outside (up = local +z for the side faces, +y for the
  // z faces), modulating the lit rgba; the other five faces are black. Sampled bilinearly, uploaded
  // at every render, so the pixels may change from frame to frame. Not owned: it must stay valid
  // during Renderer::render. Null: no image (every other field then applies as usual).
  const uint8_t* image = nullptr;
  int image_width = 0, image_height = 0;
  int image_face = 3;
};

enum class Shape { Plane, Sphere, Capsule, Cylinder, Box };

// Sizes follow MuJoCo: plane (half-x, half-y, grid spacing), sphere (r), capsule and cylinder (r, half
// length along local z), box (half extents). A plane's front face is its local +z.
struct Geom {
  Shape shape = Shape::Sphere;
  Vec3 size{0, 0, 0};
  Vec3 pos{0, 0, 0};
  Mat3 rot = kIdentity;
  Material material;
};

struct Light {
  Vec3 pos{0, 0, 1};
  Vec3 dir{0, 0, -1};
  bool directional = false;
  std::array<float, 3> ambient{0, 0, 0};
  std::array<float, 3> diffuse{0.7f, 0.7f, 0.7f};
  std::array<float, 3> specular{0.3f, 0.3f, 0.3f};
  float spot_exponent = 10.0f;
  float spot_cutoff_deg = 45.0f;  // 180 means not a spot light
};

// MuJoCo's builtin gradient skybox: colour by elevation (see envs.md §1.4) with random dots.
struct Skybox {
  std::array<float, 3> rgb1{0.4f, 0.6f, 0.8f};
  std::array<float, 3> rgb2{0.0f, 0.0f, 0.0f};
  std::array<float, 3> mark_rgb{0.0f, 0.0f, 0.0f};
  float mark_probability = 0.01f;
  uint64_t mark_seed = 0;  // the dot pattern is fixed per scene, not per frame
  bool operator==(const Skybox&) const = default;
};

// A pinhole camera looking along its local -z, with local +y up in the image and +x to the right.
struct Camera {
  Vec3 pos{0, 0, 1};
  Mat3 rot = kIdentity;
  double fovy_deg = 45.0;
  double znear = 0.01;
  double zfar = 50.0;
};

struct Scene {
  std::vector<Geom> geoms;
  // Applied afresh at every render: positions, directions and colours may change from frame to frame.
  std::vector<Light> lights;
  // MuJoCo's headlight: a directional light along the camera's view direction.
  std::array<float, 3> headlight_ambient{0.4f, 0.4f, 0.4f};
  std::array<float, 3> headlight_diffuse{0.8f, 0.8f, 0.8f};
  std::array<float, 3> headlight_specular{0.1f, 0.1f, 0.1f};
  Skybox skybox;
};

}  // namespace dn::render
