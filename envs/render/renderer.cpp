#include "envs/render/renderer.h"

#define GL_GLEXT_PROTOTYPES  // buffer objects are exported by libOSMesa itself
#include <GL/osmesa.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "lib/core/error.h"

namespace dn::render {
namespace {

// Round shapes come in levels of detail because llvmpipe pays per triangle: a geom a few pixels
// wide gets 8 slices, a close one up to MuJoCo's default 28. Stacks (pole to pole) = slices / 2.
constexpr std::array<int, 4> kSlicesPerLevel = {8, 12, 20, 28};
// Lighting is per vertex, so box faces, cylinder sides and planes are grids fine enough for a spot
// or point light's falloff to show. Under directional lights alone (the headlight and the scene's
// lights) the diffuse light is constant over a flat face and along a cylinder, so one quad per face,
// one ring and metre cells suffice: only the local viewer's specular term varies across them, and
// smoothly (big boxes keep their grid, kBoxGridPixels). llvmpipe pays per triangle: the desk, whose
// lights are all directional, draws 6.4k triangles a frame instead of 25k, its frames within 1 of 255
// but at a few edge pixels. A plane's grid is drawn in chunks, and chunks outside the view frustum are
// skipped: a 200 m floor strip seen from the side shows only a few metres of itself.
struct Tessellation {
  int cylinder_rings;
  int box_quads;  // per face and axis
  double plane_cell;
};
constexpr std::array<Tessellation, 2> kTessellations = {Tessellation{4, 4, 0.1}, Tessellation{1, 1, 1.0}};
constexpr size_t kPositionalLights = 0, kDirectionalLightsOnly = 1;  // indices into kTessellations
// Under directional lights alone a box's grid shapes only its specular highlight, and a box whose
// largest extent spans fewer framebuffer pixels than this shows none of it (the desk's legs, handles
// and bin walls: its frames stay within 1 of 255 of the fully gridded ones); bigger ones keep the grid.
constexpr double kBoxGridPixels = 100;
constexpr int kImageBoxQuads = 4;  // an image box keeps its grid: the TV's sharp highlight needs it
constexpr int kMaxPlaneCells = 1000;   // per axis; bigger planes get bigger cells
constexpr int kMinChunkCells = 8;      // per axis
constexpr int kMaxPlaneChunks = 64;    // per axis; bounds the culling work per frame
constexpr int kCheckerTexels = 300;  // MuJoCo's DMC grid texture is 300x300 for a 2x2-square tile
constexpr int kSkyTexels = 512;      // per cube face
constexpr int kMaxSceneLights = 7;   // GL guarantees 8 lights; GL_LIGHT0 is the headlight

uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

double uniform01(uint64_t& state) { return static_cast<double>(splitmix64(state) >> 11) * 0x1.0p-53; }

// MuJoCo stores texels as uint8(255 * c); the epsilon keeps a colour that is 102 up to rounding
// (101.99999) from truncating to 101.
uint8_t to_byte(double c) { return static_cast<uint8_t>(std::clamp(255.0 * c + 1e-4, 0.0, 255.0)); }

// MuJoCo's builtin gradient skybox colour for a direction (envs.md §1.4).
std::array<uint8_t, 3> sky_colour(const Skybox& sky, double x, double y, double z) {
  const double elevation = std::asin(z / std::sqrt(x * x + y * y + z * z));
  const double p = elevation / (std::numbers::pi / 2);
  const double alpha = std::clamp(0.5 * (1 + std::numbers::sqrt2 * p / std::sqrt(1 + p * p)), 0.0, 1.0);
  std::array<uint8_t, 3> rgb;
  for (int k = 0; k < 3; ++k) rgb[k] = to_byte(alpha * sky.rgb1[k] + (1 - alpha) * sky.rgb2[k]);
  return rgb;
}

// World direction of point (sc, tc) in [-1, 1]^2 of cube face `face`, as in GL's cube-map face
// selection table; texture coordinate (s, t) of a face is ((sc + 1) / 2, (tc + 1) / 2).
std::array<double, 3> cube_face_direction(int face, double sc, double tc) {
  switch (face) {
    case 0: return {1, -tc, -sc};   // +X
    case 1: return {-1, -tc, sc};   // -X
    case 2: return {sc, 1, tc};     // +Y
    case 3: return {sc, -1, -tc};   // -Y
    case 4: return {sc, -tc, 1};    // +Z
    default: return {-sc, -tc, -1};  // -Z
  }
}

// Column-major GL matrix of the rigid transform x -> rot * x + pos.
std::array<double, 16> model_matrix(const Mat3& rot, const Vec3& pos) {
  std::array<double, 16> m{};
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) m[col * 4 + row] = rot[row * 3 + col];
    m[12 + row] = pos[row];
  }
  m[15] = 1;
  return m;
}

// Column-major GL view matrix: world -> camera, the inverse of the camera's rigid transform.
std::array<double, 16> view_matrix(const Camera& camera, bool with_translation) {
  std::array<double, 16> m{};
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) m[col * 4 + row] = camera.rot[col * 3 + row];
    if (with_translation) {
      double t = 0;
      for (int k = 0; k < 3; ++k) t -= camera.rot[k * 3 + row] * camera.pos[k];
      m[12 + row] = t;
    }
  }
  m[15] = 1;
  return m;
}

// Triangle meshes live in buffer objects and are drawn with one indexed call each: llvmpipe's
// vertex path is far cheaper that way than replaying many strips.
struct Mesh {
  GLuint vertex_buffer = 0, index_buffer = 0;
  GLsizei index_count = 0;
};

class MeshBuilder {
 public:
  GLuint vertex(double x, double y, double z, double nx, double ny, double nz, double u = 0, double v = 0) {
    for (double c : {x, y, z, nx, ny, nz, u, v}) vertices_.push_back(static_cast<float>(c));
    return static_cast<GLuint>(vertices_.size() / kFloatsPerVertex - 1);
  }
  // Degenerate triangles (at the poles of a sphere grid) are dropped: they still cost setup time.
  void triangle(GLuint a, GLuint b, GLuint c) {
    if (same_position(a, b) || same_position(b, c) || same_position(c, a)) return;
    indices_.insert(indices_.end(), {a, b, c});
  }
  // Corners counter-clockwise seen from the front.
  void quad(GLuint a, GLuint b, GLuint c, GLuint d) {
    triangle(a, b, c);
    triangle(a, c, d);
  }
  // A (rows+1) x (cols+1) vertex grid from a callback, quads counter-clockwise in (col, row) order.
  template <class Vertex>
  void grid(int rows, int cols, Vertex vertex_at) {
    const GLuint first = static_cast<GLuint>(vertices_.size() / kFloatsPerVertex);
    for (int r = 0; r <= rows; ++r)
      for (int c = 0; c <= cols; ++c) vertex_at(r, c);
    const auto at = [&](int r, int c) { return first + static_cast<GLuint>(r * (cols + 1) + c); };
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) quad(at(r, c), at(r, c + 1), at(r + 1, c + 1), at(r + 1, c));
  }
  Mesh upload() const {
    Mesh mesh;
    glGenBuffers(1, &mesh.vertex_buffer);
    glBindBuffer(GL_ARRAY_BUFFER, mesh.vertex_buffer);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices_.size() * sizeof(float)), vertices_.data(),
                 GL_STATIC_DRAW);
    glGenBuffers(1, &mesh.index_buffer);
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, mesh.index_buffer);
    glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(indices_.size() * sizeof(GLuint)),
                 indices_.data(), GL_STATIC_DRAW);
    mesh.index_count = static_cast<GLsizei>(indices_.size());
    return mesh;
  }

  static constexpr int kFloatsPerVertex = 8;  // position, normal, texture coordinate

 private:
  bool same_position(GLuint a, GLuint b) const {
    const float* pa = &vertices_[a * kFloatsPerVertex];
    const float* pb = &vertices_[b * kFloatsPerVertex];
    return std::abs(pa[0] - pb[0]) < 1e-6f && std::abs(pa[1] - pb[1]) < 1e-6f && std::abs(pa[2] - pb[2]) < 1e-6f;
  }

  std::vector<float> vertices_;
  std::vector<GLuint> indices_;
};

void draw_mesh(const Mesh& mesh) {
  constexpr GLsizei stride = MeshBuilder::kFloatsPerVertex * sizeof(float);
  glBindBuffer(GL_ARRAY_BUFFER, mesh.vertex_buffer);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, mesh.index_buffer);
  glVertexPointer(3, GL_FLOAT, stride, reinterpret_cast<const void*>(0));
  glNormalPointer(GL_FLOAT, stride, reinterpret_cast<const void*>(3 * sizeof(float)));
  glTexCoordPointer(2, GL_FLOAT, stride, reinterpret_cast<const void*>(6 * sizeof(float)));
  glDrawElements(GL_TRIANGLES, mesh.index_count, GL_UNSIGNED_INT, nullptr);
}

// Latitudes lat0..lat1 of the unit sphere; rows go north, columns east, so quads face outwards.
Mesh unit_sphere_band(double lat0, double lat1, int stacks, int slices) {
  MeshBuilder mesh;
  mesh.grid(stacks, slices, [&](int r, int c) {
    const double lat = lat0 + (lat1 - lat0) * r / stacks, lon = 2 * std::numbers::pi * c / slices;
    const double x = std::cos(lat) * std::cos(lon), y = std::cos(lat) * std::sin(lon), z = std::sin(lat);
    mesh.vertex(x, y, z, x, y, z);
  });
  return mesh.upload();
}

// Radius 1, z in [-1, 1]; with_caps adds the two end disks.
Mesh unit_cylinder(bool with_caps, int slices, int rings) {
  MeshBuilder mesh;
  mesh.grid(rings, slices, [&](int r, int c) {
    const double lon = 2 * std::numbers::pi * c / slices, z = -1 + 2.0 * r / rings;
    mesh.vertex(std::cos(lon), std::sin(lon), z, std::cos(lon), std::sin(lon), 0);
  });
  if (with_caps) {
    for (double side : {1.0, -1.0}) {
      const GLuint centre = mesh.vertex(0, 0, side, 0, 0, side);
      GLuint previous = 0;
      for (int c = 0; c <= slices; ++c) {
        const double lon = 2 * std::numbers::pi * c / slices;
        const GLuint current = mesh.vertex(std::cos(lon), std::sin(lon), side, 0, 0, side);
        if (c > 0) {
          // Counter-clockwise seen from outside the cap.
          if (side > 0) mesh.triangle(centre, previous, current);
          else mesh.triangle(centre, current, previous);
        }
        previous = current;
      }
    }
  }
  return mesh.upload();
}

// The cube [-1, 1]^3; each face a grid of quads x quads, so that spot lights can vary across it.
Mesh unit_box(int quads) {
  MeshBuilder mesh;
  for (int axis = 0; axis < 3; ++axis) {
    for (double side : {1.0, -1.0}) {
      // Outward normal n and in-face axes u, v with u x v = n.
      double n[3] = {0, 0, 0}, u[3] = {0, 0, 0}, v[3] = {0, 0, 0};
      n[axis] = side;
      u[(axis + 1) % 3] = side;
      v[(axis + 2) % 3] = 1;
      mesh.grid(quads, quads, [&](int r, int c) {
        const double a = -1 + 2.0 * c / quads, b = -1 + 2.0 * r / quads;
        mesh.vertex(n[0] + a * u[0] + b * v[0], n[1] + a * u[1] + b * v[1], n[2] + a * u[2] + b * v[2], n[0],
                    n[1], n[2]);
      });
    }
  }
  return mesh.upload();
}

// The faces of the cube [-1, 1]^3 that carry an image texture: face `face` (MuJoCo's cube order +x,
// -x, +y, -y, +z, -z) alone with texture coordinates (s to the right, t down, seen from outside, up =
// +z for the side faces and +y for the z faces), or the other five without.
Mesh unit_box_image_faces(int face, bool the_image_face) {
  MeshBuilder mesh;
  for (int f = 0; f < 6; ++f) {
    if ((f == face) != the_image_face) continue;
    const int axis = f / 2;
    const double side = f % 2 == 0 ? 1 : -1;
    double n[3] = {0, 0, 0}, up[3] = {0, 0, 0};
    n[axis] = side;
    up[axis == 2 ? 1 : 2] = 1;
    // right = up x n, so that right x up = n: the grid's quads face outwards.
    const double right[3] = {up[1] * n[2] - up[2] * n[1], up[2] * n[0] - up[0] * n[2], up[0] * n[1] - up[1] * n[0]};
    mesh.grid(kImageBoxQuads, kImageBoxQuads, [&](int r, int c) {
      const double a = -1 + 2.0 * c / kImageBoxQuads, b = -1 + 2.0 * r / kImageBoxQuads;
      mesh.vertex(n[0] + a * right[0] + b * up[0], n[1] + a * right[1] + b * up[1], n[2] + a * right[2] + b * up[2],
                  n[0], n[1], n[2], (a + 1) / 2, (1 - b) / 2);
    });
  }
  return mesh.upload();
}

// A grid of nx x ny cells over [0, 1]^2 facing +z; texture coordinates are the grid coordinates.
Mesh unit_plane_chunk(int nx, int ny) {
  MeshBuilder mesh;
  mesh.grid(ny, nx, [&](int r, int c) {
    const double x = static_cast<double>(c) / nx, y = static_cast<double>(r) / ny;
    mesh.vertex(x, y, 0, 0, 0, 1, x, y);
  });
  return mesh.upload();
}

// Whether the rectangle [x0, x1] x [y0, y1] of the local z = 0 plane lies wholly outside one plane of
// the view frustum; clip is the column-major object-to-clip-space matrix.
bool outside_frustum(const std::array<double, 16>& clip, double x0, double y0, double x1, double y1) {
  std::array<std::array<double, 4>, 4> corners;
  const double xs[4] = {x0, x1, x1, x0}, ys[4] = {y0, y0, y1, y1};
  for (int k = 0; k < 4; ++k)
    for (int i = 0; i < 4; ++i) corners[k][i] = clip[i] * xs[k] + clip[4 + i] * ys[k] + clip[12 + i];
  for (int axis = 0; axis < 3; ++axis) {
    for (double side : {-1.0, 1.0}) {
      bool all_outside = true;
      for (const auto& c : corners) all_outside = all_outside && side * c[axis] > c[3];
      if (all_outside) return true;
    }
  }
  return false;
}

// Column-major 4x4 product a * b.
std::array<double, 16> multiply(const std::array<double, 16>& a, const std::array<double, 16>& b) {
  std::array<double, 16> m{};
  for (int col = 0; col < 4; ++col)
    for (int row = 0; row < 4; ++row)
      for (int k = 0; k < 4; ++k) m[col * 4 + row] += a[k * 4 + row] * b[col * 4 + k];
  return m;
}

void set_light(GLenum id, const std::array<float, 3>& ambient, const std::array<float, 3>& diffuse,
               const std::array<float, 3>& specular) {
  const GLfloat a[4] = {ambient[0], ambient[1], ambient[2], 1};
  const GLfloat d[4] = {diffuse[0], diffuse[1], diffuse[2], 1};
  const GLfloat s[4] = {specular[0], specular[1], specular[2], 1};
  glLightfv(id, GL_AMBIENT, a);
  glLightfv(id, GL_DIFFUSE, d);
  glLightfv(id, GL_SPECULAR, s);
}

// The first opaque plane with reflectance whose front the camera sees; one mirror per frame.
const Geom* reflecting_plane(const Scene& scene, const Camera& camera) {
  for (const Geom& geom : scene.geoms) {
    if (geom.shape != Shape::Plane || geom.material.reflectance <= 0 || geom.material.rgba[3] < 1) continue;
    double height = 0;  // of the camera above the plane
    for (int i = 0; i < 3; ++i) height += geom.rot[i * 3 + 2] * (camera.pos[i] - geom.pos[i]);
    if (height > 0) return &geom;
  }
  return nullptr;
}

}  // namespace

struct Renderer::Impl {
  int width, height, supersample;
  int fb_width, fb_height;
  OSMesaContext context = nullptr;
  std::vector<uint8_t> framebuffer;  // RGBA, bottom row first (OSMesa's default)

  struct RoundMeshes {
    Mesh sphere, hemisphere_top, hemisphere_bottom;
    std::array<Mesh, kTessellations.size()> tube, cylinder;  // tube = cylinder without caps
  };
  std::array<RoundMeshes, kSlicesPerLevel.size()> round_meshes;  // by level of detail
  std::array<Mesh, kTessellations.size()> box;
  size_t tessellation = kPositionalLights;  // of the frame being drawn, from its lights
  std::map<std::pair<int, int>, Mesh> plane_chunks;  // by cells per axis
  std::vector<std::pair<Checker, GLuint>> checker_textures;
  std::map<int, std::pair<Mesh, Mesh>> image_boxes;     // by image face: (that face, the other five)
  std::map<std::pair<int, int>, GLuint> image_textures;  // by (width, height); refilled at every draw
  std::array<GLuint, 6> sky_textures{};  // cube faces in GL order +x, -x, +y, -y, +z, -z
  Skybox sky_params;
  float colour_scale = 1;  // material colours are multiplied by it (the reflection pass dims them)

  Impl(int w, int h, int ss);
  ~Impl() { OSMesaDestroyContext(context); }

  void make_current();
  void init_gl_state();
  const Mesh& plane_chunk(int nx, int ny);
  void draw_plane_grid(double half_x, double half_y, const Checker* checker);
  GLuint checker_texture(const Checker& checker);
  void update_sky_textures(const Skybox& sky);
  void draw_sky(const Scene& scene, const Camera& camera);
  void set_lights(const Scene& scene, const std::array<double, 16>& world_to_eye);
  void draw_reflection(const Scene& scene, const Camera& camera, const Geom& mirror,
                       const std::array<double, 16>& view);
  double radius_pixels(const Camera& camera, const Vec3& centre, double radius) const;
  size_t detail_level(const Camera& camera, const Vec3& centre, double radius) const;
  void draw_geom(const Scene& scene, const Camera& camera, const Geom& geom);
  void draw_plane(const Scene& scene, const Camera& camera, const Geom& geom);
  void draw_image_box(const Material& mat);
  void downsample(uint8_t* out_rgb) const;
};

Renderer::Impl::Impl(int w, int h, int ss) : width(w), height(h), supersample(ss) {
  if (w <= 0 || h <= 0 || ss <= 0 || w > 4096 || h > 4096 || ss > 16)
    fail(DN_EINVAL, "Renderer: bad size " + std::to_string(w) + "x" + std::to_string(h) + " supersample " +
                        std::to_string(ss));
  fb_width = w * ss;
  fb_height = h * ss;
  framebuffer.resize(static_cast<size_t>(fb_width) * fb_height * 4);
  // At this size llvmpipe's worker threads cost more in hand-offs than they save, and they would
  // compete with the caller's own threads: rasterise in the calling thread unless the user chose
  // otherwise. llvmpipe reads it once, when the first context is created.
  static const bool threads_configured = setenv("LP_NUM_THREADS", "0", 0) == 0;
  (void)threads_configured;
  context = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, nullptr);
  if (!context) fail(DN_EUNSUPPORTED, "Renderer: OSMesaCreateContextExt failed");
  try {
    make_current();
    init_gl_state();
  } catch (...) {
    OSMesaDestroyContext(context);
    throw;
  }
}

void Renderer::Impl::make_current() {
  if (!OSMesaMakeCurrent(context, framebuffer.data(), GL_UNSIGNED_BYTE, fb_width, fb_height))
    fail(DN_EUNSUPPORTED, "Renderer: OSMesaMakeCurrent failed for " + std::to_string(fb_width) + "x" +
                              std::to_string(fb_height));
}

void Renderer::Impl::init_gl_state() {
  glViewport(0, 0, fb_width, fb_height);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glEnable(GL_NORMALIZE);  // geoms are drawn as unit shapes under non-uniform scaling
  glShadeModel(GL_SMOOTH);
  // Every mesh is closed or (planes) single-sided, so back faces never need drawing; culling them
  // halves llvmpipe's per-triangle setup work.
  glFrontFace(GL_CCW);
  glCullFace(GL_BACK);
  glEnable(GL_CULL_FACE);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);

  // Lighting as MuJoCo 2.x sets it up: no global ambient (the headlight carries it), ambient and
  // diffuse follow glColor. Specular is not kept apart from the texture: the reference floors show
  // no untinted highlight.
  const GLfloat no_ambient[4] = {0, 0, 0, 1};
  glLightModelfv(GL_LIGHT_MODEL_AMBIENT, no_ambient);
  glLightModeli(GL_LIGHT_MODEL_LOCAL_VIEWER, GL_TRUE);
  glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
  glEnable(GL_COLOR_MATERIAL);

  glEnableClientState(GL_VERTEX_ARRAY);
  glEnableClientState(GL_NORMAL_ARRAY);
  glEnableClientState(GL_TEXTURE_COORD_ARRAY);
  for (size_t level = 0; level < kSlicesPerLevel.size(); ++level) {
    const int slices = kSlicesPerLevel[level], stacks = slices / 2;
    constexpr double pole = std::numbers::pi / 2;
    RoundMeshes& round = round_meshes[level];
    round.sphere = unit_sphere_band(-pole, pole, stacks, slices);
    round.hemisphere_top = unit_sphere_band(0, pole, stacks / 2, slices);
    round.hemisphere_bottom = unit_sphere_band(-pole, 0, stacks / 2, slices);
    for (size_t t = 0; t < kTessellations.size(); ++t) {
      round.tube[t] = unit_cylinder(false, slices, kTessellations[t].cylinder_rings);
      round.cylinder[t] = unit_cylinder(true, slices, kTessellations[t].cylinder_rings);
    }
  }
  for (size_t t = 0; t < kTessellations.size(); ++t) box[t] = unit_box(kTessellations[t].box_quads);
}

const Mesh& Renderer::Impl::plane_chunk(int nx, int ny) {
  auto it = plane_chunks.find({nx, ny});
  if (it == plane_chunks.end()) it = plane_chunks.emplace(std::pair{nx, ny}, unit_plane_chunk(nx, ny)).first;
  return it->second;
}

// Draws the local rectangle [-half_x, half_x] x [-half_y, half_y] (z = 0) under the current modelview
// matrix. With a checker, texture coordinates follow local position: u = (x / square + 1) / 2.
void Renderer::Impl::draw_plane_grid(double half_x, double half_y, const Checker* checker) {
  std::array<double, 16> modelview, projection;
  glGetDoublev(GL_MODELVIEW_MATRIX, modelview.data());
  glGetDoublev(GL_PROJECTION_MATRIX, projection.data());
  const auto clip = multiply(projection, modelview);

  const double cell = std::max(kTessellations[tessellation].plane_cell, 2 * std::max(half_x, half_y) / kMaxPlaneCells);
  const int nx = std::max(1, static_cast<int>(std::ceil(2 * half_x / cell)));
  const int ny = std::max(1, static_cast<int>(std::ceil(2 * half_y / cell)));
  const int chunk_x = std::max(kMinChunkCells, (nx + kMaxPlaneChunks - 1) / kMaxPlaneChunks);
  const int chunk_y = std::max(kMinChunkCells, (ny + kMaxPlaneChunks - 1) / kMaxPlaneChunks);
  const double cell_x = 2 * half_x / nx, cell_y = 2 * half_y / ny;
  for (int j = 0; j < ny; j += chunk_y) {
    for (int i = 0; i < nx; i += chunk_x) {
      const int cells_x = std::min(chunk_x, nx - i), cells_y = std::min(chunk_y, ny - j);
      const double x0 = -half_x + i * cell_x, y0 = -half_y + j * cell_y;
      const double width = cells_x * cell_x, height = cells_y * cell_y;
      if (outside_frustum(clip, x0, y0, x0 + width, y0 + height)) continue;
      if (checker) {
        glMatrixMode(GL_TEXTURE);
        glLoadIdentity();
        glTranslated(0.5, 0.5, 0);
        glScaled(1 / (2 * checker->square), 1 / (2 * checker->square), 1);
        glTranslated(x0, y0, 0);
        glScaled(width, height, 1);
        glMatrixMode(GL_MODELVIEW);
      }
      glPushMatrix();
      glTranslated(x0, y0, 0);
      glScaled(width, height, 1);
      draw_mesh(plane_chunk(cells_x, cells_y));
      glPopMatrix();
    }
  }
  if (checker) {
    glMatrixMode(GL_TEXTURE);
    glLoadIdentity();
    glMatrixMode(GL_MODELVIEW);
  }
}

GLuint Renderer::Impl::checker_texture(const Checker& checker) {
  for (const auto& [params, texture] : checker_textures)
    if (params == checker) return texture;

  // One texture tile = 2x2 squares spanning local [-square, square)^2 (texture coordinate
  // u = (x / square + 1) / 2), so square (i, j) = (floor(x / square), floor(y / square)) has the
  // colour of texel quadrant (i mod 2, j mod 2), and the tile borders fall on odd multiples of square.
  constexpr int n = kCheckerTexels;
  std::vector<uint8_t> texels(n * n * 3);
  const auto to_bytes = [](const std::array<float, 3>& c) {
    return std::array<uint8_t, 3>{to_byte(c[0]), to_byte(c[1]), to_byte(c[2])};
  };
  const auto rgb1 = to_bytes(checker.rgb1), rgb2 = to_bytes(checker.rgb2), mark = to_bytes(checker.mark_rgb);
  for (int row = 0; row < n; ++row) {
    for (int col = 0; col < n; ++col) {
      const bool odd_i = col < n / 2, odd_j = row < n / 2;  // u < 1/2 <=> i = -1
      const bool edge = row == 0 || col == 0 || row == n - 1 || col == n - 1;
      const auto& rgb = edge ? mark : (odd_i == odd_j ? rgb2 : rgb1);
      std::copy(rgb.begin(), rgb.end(), texels.begin() + (row * n + col) * 3);
    }
  }
  GLuint texture = 0;
  glGenTextures(1, &texture);
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
  // Nearest sampling is exact here (square borders fall on texel borders) and far cheaper in
  // llvmpipe than (mip-mapped) linear filtering; supersampling smooths the minified far field.
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, n, n, 0, GL_RGB, GL_UNSIGNED_BYTE, texels.data());
  checker_textures.emplace_back(checker, texture);
  return texture;
}

void Renderer::Impl::update_sky_textures(const Skybox& sky) {
  if (sky_textures[0] != 0 && sky == sky_params) return;
  if (sky_textures[0] == 0) glGenTextures(6, sky_textures.data());
  sky_params = sky;
  constexpr int n = kSkyTexels;
  std::vector<uint8_t> texels(n * n * 3);
  uint64_t rng = sky.mark_seed;
  for (int face = 0; face < 6; ++face) {
    for (int row = 0; row < n; ++row) {
      for (int col = 0; col < n; ++col) {
        const auto d = cube_face_direction(face, 2.0 * (col + 0.5) / n - 1, 2.0 * (row + 0.5) / n - 1);
        auto rgb = sky_colour(sky, d[0], d[1], d[2]);
        if (uniform01(rng) < sky.mark_probability)
          rgb = {to_byte(sky.mark_rgb[0]), to_byte(sky.mark_rgb[1]), to_byte(sky.mark_rgb[2])};
        std::copy(rgb.begin(), rgb.end(), texels.begin() + (row * n + col) * 3);
      }
    }
    glBindTexture(GL_TEXTURE_2D, sky_textures[face]);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    // The gradient changes by under half a level per texel, so nearest sampling loses nothing.
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, n, n, 0, GL_RGB, GL_UNSIGNED_BYTE, texels.data());
  }
}

void Renderer::Impl::draw_sky(const Scene& scene, const Camera& camera) {
  update_sky_textures(scene.skybox);
  // A world-aligned cube centred on the camera, between the near and far planes, one 2-D texture
  // per face (a cube-map lookup costs llvmpipe twice as much per pixel). It is drawn after the
  // opaque geoms at depth 1, so only pixels they left uncovered are shaded.
  const double half = 0.5 * (camera.znear + camera.zfar) / std::numbers::sqrt3;
  const auto view = view_matrix(camera, false);
  glMatrixMode(GL_MODELVIEW);
  glLoadMatrixd(view.data());
  glDisable(GL_LIGHTING);
  glDisable(GL_CULL_FACE);  // the cube is seen from inside
  glDepthRange(1, 1);
  glDepthMask(GL_FALSE);
  glEnable(GL_TEXTURE_2D);
  glTexEnvi(GL_TEXTURE_ENV, GL_TEXTURE_ENV_MODE, GL_REPLACE);
  for (int face = 0; face < 6; ++face) {
    glBindTexture(GL_TEXTURE_2D, sky_textures[face]);
    glBegin(GL_QUADS);
    for (const auto& [s, t] : {std::pair{0, 0}, {1, 0}, {1, 1}, {0, 1}}) {
      const auto d = cube_face_direction(face, 2.0 * s - 1, 2.0 * t - 1);
      glTexCoord2d(s, t);
      glVertex3d(half * d[0], half * d[1], half * d[2]);
    }
    glEnd();
  }
  glDisable(GL_TEXTURE_2D);
  glDepthMask(GL_TRUE);
  glDepthRange(0, 1);
  glEnable(GL_CULL_FACE);
  glEnable(GL_LIGHTING);
}

void Renderer::Impl::set_lights(const Scene& scene, const std::array<double, 16>& world_to_eye) {
  glEnable(GL_LIGHTING);
  // The headlight is fixed in eye space: directional, shining along the view direction (-z).
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  const GLfloat towards_viewer[4] = {0, 0, 1, 0};
  glLightfv(GL_LIGHT0, GL_POSITION, towards_viewer);
  set_light(GL_LIGHT0, scene.headlight_ambient, scene.headlight_diffuse, scene.headlight_specular);
  glEnable(GL_LIGHT0);

  // Scene lights are given in world coordinates, so they are placed under the view matrix.
  glLoadMatrixd(world_to_eye.data());
  const int count = std::min<int>(static_cast<int>(scene.lights.size()), kMaxSceneLights);
  for (int i = 0; i < kMaxSceneLights; ++i) {
    const GLenum id = GL_LIGHT1 + i;
    if (i >= count) {
      glDisable(id);
      continue;
    }
    const Light& light = scene.lights[i];
    set_light(id, light.ambient, light.diffuse, light.specular);
    const GLfloat dir[3] = {static_cast<GLfloat>(light.dir[0]), static_cast<GLfloat>(light.dir[1]),
                            static_cast<GLfloat>(light.dir[2])};
    if (light.directional) {
      const GLfloat towards_light[4] = {-dir[0], -dir[1], -dir[2], 0};
      glLightfv(id, GL_POSITION, towards_light);
      glLightf(id, GL_SPOT_CUTOFF, 180);
    } else {
      const GLfloat pos[4] = {static_cast<GLfloat>(light.pos[0]), static_cast<GLfloat>(light.pos[1]),
                              static_cast<GLfloat>(light.pos[2]), 1};
      glLightfv(id, GL_POSITION, pos);
      glLightfv(id, GL_SPOT_DIRECTION, dir);
      // GL accepts cutoffs in [0, 90] or exactly 180 (no spot).
      const float cutoff = light.spot_cutoff_deg >= 90 ? 180.0f : std::max(light.spot_cutoff_deg, 0.0f);
      glLightf(id, GL_SPOT_CUTOFF, cutoff);
      glLightf(id, GL_SPOT_EXPONENT, std::clamp(light.spot_exponent, 0.0f, 128.0f));
    }
    glEnable(id);
  }
}

// The radius in framebuffer pixels of a sphere of `radius` at `centre`, seen from its nearest point.
double Renderer::Impl::radius_pixels(const Camera& camera, const Vec3& centre, double radius) const {
  const double distance = std::max(std::hypot(centre[0] - camera.pos[0], centre[1] - camera.pos[1],
                                              centre[2] - camera.pos[2]) - radius, camera.znear);
  const double pixels_per_unit = fb_height / (2 * std::tan(camera.fovy_deg * std::numbers::pi / 360));
  return radius / distance * pixels_per_unit;
}

// The coarsest level whose polygonal silhouette stays within about half a framebuffer pixel of the
// true circle: a circle of radius R pixels drawn as an n-gon is off by R (1 - cos(pi / n)) ~ R pi^2 / 2n^2.
size_t Renderer::Impl::detail_level(const Camera& camera, const Vec3& centre, double radius) const {
  const double slices_needed = std::numbers::pi * std::sqrt(radius_pixels(camera, centre, radius));
  for (size_t level = 0; level + 1 < kSlicesPerLevel.size(); ++level)
    if (kSlicesPerLevel[level] >= slices_needed) return level;
  return kSlicesPerLevel.size() - 1;
}

void Renderer::Impl::draw_geom(const Scene& scene, const Camera& camera, const Geom& geom) {
  const Material& mat = geom.material;
  const float k = colour_scale;
  const GLfloat specular[4] = {k * mat.specular, k * mat.specular, k * mat.specular, 1};
  glMaterialfv(GL_FRONT_AND_BACK, GL_SPECULAR, specular);
  glMaterialf(GL_FRONT_AND_BACK, GL_SHININESS, std::clamp(128 * mat.shininess, 0.0f, 128.0f));
  glColor4f(k * mat.rgba[0], k * mat.rgba[1], k * mat.rgba[2], mat.rgba[3]);

  const auto model = model_matrix(geom.rot, geom.pos);
  glPushMatrix();
  glMultMatrixd(model.data());
  const double r = geom.size[0], half_length = geom.size[1];
  const RoundMeshes& round = round_meshes[detail_level(camera, geom.pos, r)];
  switch (geom.shape) {
    case Shape::Plane:
      draw_plane(scene, camera, geom);
      break;
    case Shape::Sphere:
      glScaled(r, r, r);
      draw_mesh(round.sphere);
      break;
    case Shape::Capsule:
      glPushMatrix();
      glScaled(r, r, half_length);
      draw_mesh(round.tube[tessellation]);
      glPopMatrix();
      glPushMatrix();
      glTranslated(0, 0, half_length);
      glScaled(r, r, r);
      draw_mesh(round.hemisphere_top);
      glPopMatrix();
      glTranslated(0, 0, -half_length);
      glScaled(r, r, r);
      draw_mesh(round.hemisphere_bottom);
      break;
    case Shape::Cylinder:
      glScaled(r, r, half_length);
      draw_mesh(round.cylinder[tessellation]);
      break;
    case Shape::Box: {
      glScaled(geom.size[0], geom.size[1], geom.size[2]);
      if (mat.image) {
        draw_image_box(mat);
        break;
      }
      const double half_extent = std::max({geom.size[0], geom.size[1], geom.size[2]});
      const bool gridded =
          tessellation == kPositionalLights || 2 * radius_pixels(camera, geom.pos, half_extent) >= kBoxGridPixels;
      draw_mesh(box[gridded ? kPositionalLights : tessellation]);
      break;
    }
  }
  glPopMatrix();
}

// Called with the plane's model matrix loaded and its material set.
void Renderer::Impl::draw_plane(const Scene& scene, const Camera& camera, const Geom& geom) {
  const Material& mat = geom.material;
  // MuJoCo treats a zero plane size as infinite; zfar reaches the far clipping plane.
  const double hx = geom.size[0] > 0 ? geom.size[0] : camera.zfar;
  const double hy = geom.size[1] > 0 ? geom.size[1] : camera.zfar;
  if (!mat.textured) {
    draw_plane_grid(hx, hy, nullptr);
    return;
  }

  // MuJoCo lights in separate passes (headlight, then each shadow-casting light added on top), each
  // clamped to 1 before the texture modulates it: a top-down floor shows texel * (1 + spot), not
  // texel * 1. Reproduced in one pass: the headlight's share is clamped here on the CPU (it is
  // constant over a plane: directional light, flat normal), the lit colour is computed at half
  // strength so sums up to 2 survive GL's clamp, and the texture stage doubles it back.
  const double cos_headlight = std::max(0.0, camera.rot[2] * geom.rot[2] + camera.rot[5] * geom.rot[5] +
                                                 camera.rot[8] * geom.rot[8]);
  std::array<float, 3> ambient = scene.headlight_ambient, diffuse = scene.headlight_diffuse;
  for (int c = 0; c < 3; ++c) {
    const double intensity = ambient[c] + diffuse[c] * cos_headlight;
    if (intensity > 1) {
      ambient[c] = static_cast<float>(ambient[c] / intensity);
      diffuse[c] = static_cast<float>(diffuse[c] / intensity);
    }
  }
  set_light(GL_LIGHT0, ambient, diffuse, scene.headlight_specular);
  const float half = 0.5f * colour_scale;
  glColor4f(half * mat.rgba[0], half * mat.rgba[1], half * mat.rgba[2], mat.rgba[3]);
  glTexEnvi(GL_TEXTURE_ENV, GL_TEXTURE_ENV_MODE, GL_COMBINE);
  glTexEnvi(GL_TEXTURE_ENV, GL_COMBINE_RGB, GL_MODULATE);
  glTexEnvi(GL_TEXTURE_ENV, GL_SOURCE0_RGB, GL_TEXTURE);
  glTexEnvi(GL_TEXTURE_ENV, GL_SOURCE1_RGB, GL_PRIMARY_COLOR);
  glTexEnvf(GL_TEXTURE_ENV, GL_RGB_SCALE, 2);
  glTexEnvi(GL_TEXTURE_ENV, GL_COMBINE_ALPHA, GL_REPLACE);
  glTexEnvi(GL_TEXTURE_ENV, GL_SOURCE0_ALPHA, GL_PRIMARY_COLOR);

  glBindTexture(GL_TEXTURE_2D, checker_texture(mat.checker));
  glEnable(GL_TEXTURE_2D);
  draw_plane_grid(hx, hy, &mat.checker);
  glDisable(GL_TEXTURE_2D);
  set_light(GL_LIGHT0, scene.headlight_ambient, scene.headlight_diffuse, scene.headlight_specular);
}

// Called with the box's scaled model matrix loaded and its material set (colour, specular).
void Renderer::Impl::draw_image_box(const Material& mat) {
  auto it = image_boxes.find(mat.image_face);
  if (it == image_boxes.end())
    it = image_boxes
             .emplace(mat.image_face, std::pair{unit_box_image_faces(mat.image_face, true),
                                                unit_box_image_faces(mat.image_face, false)})
             .first;

  auto [tex, inserted] = image_textures.try_emplace({mat.image_width, mat.image_height}, 0);
  if (inserted) {
    glGenTextures(1, &tex->second);
    glBindTexture(GL_TEXTURE_2D, tex->second);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    // MuJoCo samples textures bilinearly; the screen is magnified, so no mip-maps are needed.
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, mat.image_width, mat.image_height, 0, GL_RGB, GL_UNSIGNED_BYTE, mat.image);
  } else {
    glBindTexture(GL_TEXTURE_2D, tex->second);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, mat.image_width, mat.image_height, GL_RGB, GL_UNSIGNED_BYTE, mat.image);
  }
  // texel * lit colour, alpha from the material.
  glTexEnvi(GL_TEXTURE_ENV, GL_TEXTURE_ENV_MODE, GL_COMBINE);
  glTexEnvi(GL_TEXTURE_ENV, GL_COMBINE_RGB, GL_MODULATE);
  glTexEnvi(GL_TEXTURE_ENV, GL_SOURCE0_RGB, GL_TEXTURE);
  glTexEnvi(GL_TEXTURE_ENV, GL_SOURCE1_RGB, GL_PRIMARY_COLOR);
  glTexEnvf(GL_TEXTURE_ENV, GL_RGB_SCALE, 1);
  glTexEnvi(GL_TEXTURE_ENV, GL_COMBINE_ALPHA, GL_REPLACE);
  glTexEnvi(GL_TEXTURE_ENV, GL_SOURCE0_ALPHA, GL_PRIMARY_COLOR);
  glEnable(GL_TEXTURE_2D);
  draw_mesh(it->second.first);
  glDisable(GL_TEXTURE_2D);

  // The zeroed faces of the cube texture: black times any light (specular included) stays black.
  const GLfloat black[4] = {0, 0, 0, 1};
  glMaterialfv(GL_FRONT_AND_BACK, GL_SPECULAR, black);
  glColor4f(0, 0, 0, mat.rgba[3]);
  draw_mesh(it->second.second);
}

// Draws the mirror image of the opaque scene in `mirror` with colours scaled by its reflectance, and
// leaves the depth buffer clear. The mirror plane is then drawn additively on top: the reference
// floors keep their full lit colour (texel * (1 + spot)) and only gain the faint reflections, and
// no sky is reflected.
void Renderer::Impl::draw_reflection(const Scene& scene, const Camera& camera, const Geom& mirror,
                                     const std::array<double, 16>& view) {
  const double n[3] = {mirror.rot[2], mirror.rot[5], mirror.rot[8]};  // the plane's local z in world
  const double offset = n[0] * mirror.pos[0] + n[1] * mirror.pos[1] + n[2] * mirror.pos[2];
  // x -> x - 2 (n.x - offset) n
  std::array<double, 16> reflect{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) reflect[j * 4 + i] = (i == j) - 2 * n[i] * n[j];
    reflect[12 + i] = 2 * offset * n[i];
  }
  reflect[15] = 1;
  const auto mirrored_view = multiply(view, reflect);
  set_lights(scene, mirrored_view);  // the lights' mirror images light the mirror images

  // Keep only the mirror images of what lies in front of the plane (they lie behind it).
  glMatrixMode(GL_MODELVIEW);
  glLoadMatrixd(view.data());
  const GLdouble behind_plane[4] = {-n[0], -n[1], -n[2], offset};
  glClipPlane(GL_CLIP_PLANE0, behind_plane);
  glEnable(GL_CLIP_PLANE0);
  glFrontFace(GL_CW);  // a reflection turns counter-clockwise faces clockwise
  glLoadMatrixd(mirrored_view.data());
  colour_scale = mirror.material.reflectance;
  for (const Geom& geom : scene.geoms)
    if (geom.material.rgba[3] >= 1 && &geom != &mirror) draw_geom(scene, camera, geom);
  colour_scale = 1;
  glFrontFace(GL_CCW);
  glDisable(GL_CLIP_PLANE0);
  glClear(GL_DEPTH_BUFFER_BIT);
}

void Renderer::Impl::downsample(uint8_t* out_rgb) const {
  const int n = supersample * supersample;
  const size_t stride = static_cast<size_t>(fb_width) * 4;
  for (int y = 0; y < height; ++y) {
    // Output row 0 is the top; the framebuffer's first row is the bottom.
    const uint8_t* block_row = framebuffer.data() + static_cast<size_t>(height - 1 - y) * supersample * stride;
    for (int x = 0; x < width; ++x) {
      unsigned sum[3] = {0, 0, 0};
      for (int sy = 0; sy < supersample; ++sy) {
        const uint8_t* p = block_row + sy * stride + static_cast<size_t>(x) * supersample * 4;
        for (int sx = 0; sx < supersample; ++sx, p += 4) {
          sum[0] += p[0];
          sum[1] += p[1];
          sum[2] += p[2];
        }
      }
      for (int k = 0; k < 3; ++k) *out_rgb++ = static_cast<uint8_t>((sum[k] + n / 2) / n);
    }
  }
}

Renderer::Renderer(int width, int height, int supersample)
    : impl_(std::make_unique<Impl>(width, height, supersample)) {}

Renderer::~Renderer() = default;

int Renderer::width() const { return impl_->width; }
int Renderer::height() const { return impl_->height; }

void Renderer::render(const Scene& scene, const Camera& camera, uint8_t* out_rgb) {
  if (!out_rgb) fail(DN_EINVAL, "Renderer::render: out_rgb is null");
  if (!(camera.znear > 0 && camera.zfar > camera.znear && camera.fovy_deg > 0 && camera.fovy_deg < 180))
    fail(DN_EINVAL, "Renderer::render: bad camera (need 0 < znear < zfar, 0 < fovy < 180)");
  for (const Geom& geom : scene.geoms) {
    const Material& mat = geom.material;
    if (!mat.image) continue;
    if (geom.shape != Shape::Box || mat.image_width <= 0 || mat.image_height <= 0 || mat.image_width > 4096 ||
        mat.image_height > 4096 || mat.image_face < 0 || mat.image_face > 5)
      fail(DN_EINVAL, "Renderer::render: an image texture needs a box geom, a size in [1, 4096]^2 and a face in [0, 5]");
  }
  Impl& r = *impl_;
  r.make_current();  // another Renderer may have been current on this thread

  glClearColor(0, 0, 0, 1);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glMatrixMode(GL_PROJECTION);
  glLoadIdentity();
  const double top = camera.znear * std::tan(camera.fovy_deg * std::numbers::pi / 360);
  const double right = top * r.fb_width / r.fb_height;
  glFrustum(-right, right, -top, top, camera.znear, camera.zfar);

  const size_t lights = std::min<size_t>(scene.lights.size(), kMaxSceneLights);
  const bool directional_only =
      std::all_of(scene.lights.begin(), scene.lights.begin() + lights, [](const Light& l) { return l.directional; });
  r.tessellation = directional_only ? kDirectionalLightsOnly : kPositionalLights;
  const auto view = view_matrix(camera, true);
  const Geom* mirror = reflecting_plane(scene, camera);
  if (mirror) r.draw_reflection(scene, camera, *mirror, view);
  r.set_lights(scene, view);
  glMatrixMode(GL_MODELVIEW);
  glLoadMatrixd(view.data());
  if (mirror) {
    // First, so that nothing behind the mirror shows through it; added onto the reflection.
    glEnable(GL_BLEND);
    glBlendFunc(GL_ONE, GL_ONE);
    r.draw_geom(scene, camera, *mirror);
    glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
    glDisable(GL_BLEND);
  }
  for (const Geom& geom : scene.geoms)
    if (geom.material.rgba[3] >= 1 && &geom != mirror) r.draw_geom(scene, camera, geom);
  // A sky that is black everywhere shows the clear colour: skipping it changes no byte.
  const Skybox& sky = scene.skybox;
  constexpr std::array<float, 3> black{0, 0, 0};
  if (!(sky.rgb1 == black && sky.rgb2 == black && (sky.mark_rgb == black || sky.mark_probability <= 0)))
    r.draw_sky(scene, camera);
  // Translucent geoms last, blended over everything without hiding each other.
  glLoadMatrixd(view.data());
  glEnable(GL_BLEND);
  glDepthMask(GL_FALSE);
  for (const Geom& geom : scene.geoms)
    if (geom.material.rgba[3] < 1) r.draw_geom(scene, camera, geom);
  glDepthMask(GL_TRUE);
  glDisable(GL_BLEND);

  glFinish();
  r.downsample(out_rgb);
}

}  // namespace dn::render
