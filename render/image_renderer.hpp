// One image at a time: what per-env renderers do today. One mjr_render and one mjr_readPixels per
// image, in the calling thread, in an offscreen buffer of one image. It is the benchmark baseline
// and the tests' reference for what one camera alone looks like.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <mujoco/mujoco.h>

#include "render/context.hpp"
#include "render/lod.hpp"

namespace hands::render {

class ImageRenderer {
 public:
  // Makes its GL context current on the calling thread; call render() on that thread only (it
  // makes the context current again if another renderer's is).
  // cull: drop off-screen geoms first (render/cull.hpp); off is what per-env renderers do today.
  // lod: the same level of detail per camera as the atlas's (render/lod.hpp).
  ImageRenderer(const mjModel* model, int width, int height, bool cull = false, LodConfig lod = {});
  ~ImageRenderer();
  ImageRenderer(const ImageRenderer&) = delete;
  ImageRenderer& operator=(const ImageRenderer&) = delete;

  // out: (3, H, W) uint8, top row first.
  void render(uint8_t* out, mjData* data, int camera);
  // As AtlasConfig::decorate: applied to the scene after mjv_updateScene.
  void set_decorate(std::function<void(const mjData*, mjvScene*)> f) { decorate_ = std::move(f); }

 private:
  int width_;
  int height_;
  bool cull_;
  ModelPtr model_;
  LodModels lod_;
  std::unique_ptr<GlContext> gl_;
  mjvScene scene_;
  mjvOption option_;
  mjvPerturb perturb_;
  std::vector<mjvGeom> visible_;  // (maxgeom) culling scratch
  std::vector<uint8_t> rgb_;  // (H, W, 3), bottom row first
  std::function<void(const mjData*, mjvScene*)> decorate_;
};

}  // namespace hands::render
