// Level of detail per camera. llvmpipe's time per view is vertex work (render/README.md, the probe
// in bench/bench_probe.cpp), and MuJoCo 2.2 builds its round primitives once per mjrContext at the
// model's vis.quality (numslices x numstacks) and draws a plane as a grid of cells (one cell per
// size[2] of it). So:
//   - a fixed camera far from the round geoms it sees gets the coarsest tessellation whose facets
//     stay within max_error_px of the true outline (its own mjrContext, never finer than the
//     model's quality); a moving camera (the wrist camera) keeps the model's quality;
//   - planes are drawn as one cell when the grid cannot change a pixel's lighting: no shadows, no
//     reflections and only directional lights (MuJoCo's headlight is one), so per-vertex lighting is
//     the same all over the plane. The image then differs from the subdivided one by rounding only.
#pragma once
#include <vector>

#include <mujoco/mujoco.h>

namespace hands::render {

// Defaults chosen by measurement (render/README.md): flat planes make the one-at-a-time baseline
// 1.6 x faster and the wrist camera's images identical (the atlas draws the far camera's floor
// once, in its static layer); coarser tessellation of the far camera gained 1.05 x for 32-36 dB
// PSNR, so it is off.
struct LodConfig {
  bool enabled = true;        // both below; off: the model's quality everywhere (full detail)
  bool flat_planes = true;    // planes as one cell where allowed
  bool tessellation = false;  // per-camera tessellation of round geoms
  // Largest distance in pixels between a round geom's facetted and true outline, for the nearest
  // round geom a fixed camera sees at the initial state (its sagitta r (1 - cos(pi / numslices))).
  float max_error_px = 1.0f;
};

struct Quality {
  int numslices = 0;
  int numstacks = 0;
  int numquads = 0;
  bool operator==(const Quality&) const = default;
};

Quality model_quality(const mjModel* model);

// The quality camera `cam` is drawn with in an image of width x height (see above).
Quality camera_quality(const mjModel* model, int cam, int width, int height, const LodConfig& lod);

// Whether planes may be drawn as one cell (see above). The project's scene flags turn shadows and
// reflections off (render/context.hpp), so this asks about the lights.
bool planes_may_be_flat(const mjModel* model);

// Makes MuJoCo draw every plane of `model` (a render copy) as one grid cell: its rendering spacing
// size[2] set to the plane's full extent. Collision is unaffected (render copies never step).
void flatten_planes(mjModel* model);

// Per distinct quality the cameras need, the model copy an mjrContext is built from.
// level_of[c]: index into models for camera id c (0 for cameras not asked about).
struct LodModels {
  std::vector<mjModel*> models;  // owned; [0] is the base (the model's own quality)
  std::vector<int> level_of;     // (ncam)
  LodModels() = default;
  // cameras: the camera ids to draw (empty: all of the model's).
  LodModels(const mjModel* base, int width, int height, const LodConfig& lod, const std::vector<int>& cameras = {});
  // models[1..], as GlContext takes them.
  std::vector<const mjModel*> levels() const { return {models.begin() + (models.empty() ? 0 : 1), models.end()}; }
  ~LodModels();
  LodModels(const LodModels&) = delete;
  LodModels& operator=(const LodModels&) = delete;
  LodModels(LodModels&& o) noexcept : models(std::move(o.models)), level_of(std::move(o.level_of)) {}
  LodModels& operator=(LodModels&& o) noexcept;
};

}  // namespace hands::render
