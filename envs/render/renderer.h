// Offscreen OpenGL renderer of a Scene (OSMesa, legacy fixed-function GL), imitating MuJoCo 2.x's look.
#pragma once

#include <cstdint>
#include <memory>

#include "envs/render/scene.h"

namespace dn::render {

// One private OSMesa context per Renderer. A Renderer may be used from any thread, but only from one
// thread at a time; several Renderers (in one thread or in several) do not disturb each other.
class Renderer {
 public:
  // Renders internally at (width*supersample) x (height*supersample) and box-filters down; 2 (4 samples
  // per pixel) imitates MuJoCo's 4x MSAA. Throws dn::Error(DN_EINVAL) for bad sizes and
  // dn::Error(DN_EUNSUPPORTED) if OSMesa cannot create or bind a context.
  Renderer(int width, int height, int supersample = 2);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders scene from camera into out_rgb: width*height*3 bytes, RGB, row 0 = top of the image.
  // Deterministic: the same scene and camera give the same bytes in every Renderer of this size.
  void render(const Scene& scene, const Camera& camera, uint8_t* out_rgb);

  int width() const;
  int height() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dn::render
