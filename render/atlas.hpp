// The tiled atlas renderer: every camera of every env drawn as one tile of one framebuffer per
// render context, one draw pass and one read-back per context per step, then de-tiled in parallel
// into the observation array.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "render/context.hpp"
#include "render/lod.hpp"

namespace hands::render {

struct AtlasConfig {
  int width = 84;                   // tile (observation) width
  int height = 84;                  // tile (observation) height
  int contexts = 2;                 // render contexts, each on its own thread, each a share of tiles
                                    // (at most one per tile)
  Target target = Target::kWindow;  // draw into OSMesa's own buffer or MuJoCo's offscreen FBO
  // One mjv_updateScene per env and share of a context; its other cameras only re-aim the scene
  // camera (mjv_updateCamera). The geoms do not depend on the camera, so images are identical.
  bool share_scene = true;
  // Drop geoms outside each tile's view frustum before mjr_render (render/cull.hpp). Images are
  // identical; the vertex work of off-screen geoms is saved.
  bool cull = true;
  // glFlush after every this many tiles of a context (0: never). llvmpipe's per-draw cost grows
  // with the draws queued since its last flush; measured in render/README.md.
  int flush_every = 4;
  // Fixed cameras on static bodies see the static world (geoms of bodies without joints or mocap
  // ancestors) the same in every env and step: draw it once per tile into a cached colour + depth
  // layer, then per step draw only the moving geoms and composite by depth while de-tiling.
  // Used only with kWindow, all lights static and no transparent geom (else ignored).
  bool static_layer = true;
  // Level of detail (render/lod.hpp): planes as one cell where that cannot change the lighting,
  // fixed cameras with the coarsest tessellation their error bound allows. Per-camera
  // tessellation needs kWindow (every level draws into the one window buffer); with kOffscreen
  // only the planes are simplified (tested: an offscreen level would draw into its own FBO).
  LodConfig lod;
  // Per-env looks the model cannot hold (envs::Task::decorate_scene: the cube suite's table
  // texture and distractor colours), applied to the scene after every mjv_updateScene. It may
  // change only geoms of moving bodies (the static layer is drawn once for all envs and steps).
  std::function<void(const mjData*, mjvScene*)> decorate;
};

// Seconds spent per stage, summed over draw() calls. scene/render/finish are summed over contexts
// (which run at the same time), so with several contexts they add up to more than `total`.
struct AtlasTimes {
  double scene = 0;   // mjv_updateScene / mjv_updateCamera
  double render = 0;  // mjr_render (llvmpipe vertex work and binning)
  double finish = 0;  // glFinish or mjr_readPixels (rasterisation and read-back)
  double detile = 0;  // atlas -> (N, C, 3, H, W)
  double total = 0;   // wall time of draw()
  int64_t draws = 0;
};

class Atlas {
 public:
  // cameras: MuJoCo camera ids drawn for every env, in this order (C of them). `model` must outlive
  // the atlas only during construction (the atlas keeps its own copy).
  Atlas(const mjModel* model, int num_envs, std::vector<int> cameras, AtlasConfig cfg = {});
  ~Atlas();
  Atlas(const Atlas&) = delete;
  Atlas& operator=(const Atlas&) = delete;

  // Draws every (env, camera) tile from datas[e] (num_envs of them) and fills obs().
  void draw(mjData* const* datas);

  const uint8_t* obs() const { return obs_.data(); }  // (N, C, 3, H, W), top row first
  size_t obs_size() const { return obs_.size(); }
  int num_envs() const { return num_envs_; }
  int num_cameras() const { return int(cameras_.size()); }
  int width() const { return cfg_.width; }
  int height() const { return cfg_.height; }
  const AtlasConfig& config() const { return cfg_; }
  int grid_cols() const { return cols_; }
  int grid_rows() const { return rows_; }
  // Whether camera index c (0..C-1) draws over the cached static layer.
  bool uses_static_layer(int c) const { return use_static_ && cam_static_[c]; }
  // The tessellation camera index c (0..C-1) is drawn with.
  Quality camera_quality(int c) const { return cam_quality_[size_t(c)]; }

  const AtlasTimes& times() const { return times_; }
  void reset_times() { times_ = {}; }

 private:
  struct Worker;
  void run_worker(Worker& w);
  void draw_share(Worker& w);
  void detile();
  void build_static_layer(Worker& w);
  void render_tile(Worker& w, int t, int pass);

  AtlasConfig cfg_;
  int num_envs_;
  std::vector<int> cameras_;
  int tiles_;
  int cols_;
  int rows_;
  int buf_w_;                     // window buffer width: grid width rounded up to 16 pixels
  ModelPtr model_;
  std::vector<char> static_body_;  // (nbody) body never moves
  std::vector<char> cam_static_;   // (C) camera c may use the static layer
  LodModels lod_;                  // the mjrContext levels' models
  std::vector<int> cam_level_;     // (C) level of camera c in every worker's GlContext
  std::vector<Quality> cam_quality_;  // (C)
  bool use_static_ = false;
  std::vector<uint8_t> obs_;  // (N, C, 3, H, W)
  std::vector<std::unique_ptr<Worker>> workers_;
  mjData* const* datas_ = nullptr;
  bool stop_ = false;
  AtlasTimes times_;
  struct Sync;
  std::unique_ptr<Sync> sync_;
};

// A PNG grid of every camera of every env: rows = envs, columns = cameras, with a 2-pixel white
// separator. obs: (n, c, 3, h, w) top row first.
void write_grid_png(const std::string& path, const uint8_t* obs, int n, int c, int h, int w);
// The same grid as an image in memory: (grid_height, grid_width, 3) RGB, top row first.
std::vector<uint8_t> grid_image(const uint8_t* obs, int n, int c, int h, int w, int& grid_height,
                                int& grid_width);

}  // namespace hands::render
