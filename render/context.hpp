// One OSMesa (Mesa llvmpipe) context with a MuJoCo render context on top, and the render settings
// every renderer of this project shares so that all of them draw the same picture.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include <mujoco/mujoco.h>

namespace hands::render {

// Where mjr_render draws. kWindow: OSMesa's own buffer, which is memory this process owns, so a
// read-back is a glFinish and a read of that memory. kOffscreen: MuJoCo's offscreen FBO, read back
// with mjr_readPixels (a glReadPixels copy). Measured: see render/README.md.
enum class Target { kWindow, kOffscreen };

// LP_NUM_THREADS used when the environment does not set it (measured: see render/README.md).
inline constexpr int kDefaultLlvmpipeThreads = 0;

// Sets llvmpipe's rasteriser thread count (LP_NUM_THREADS). Mesa reads it once per process, when
// the first context is made; returns false (and changes nothing) if that has already happened.
bool set_llvmpipe_threads(int threads);

// The LP_NUM_THREADS value in force (or to be used by the first context).
int llvmpipe_threads();

struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
using ModelPtr = std::unique_ptr<mjModel, ModelDeleter>;

// A copy of `model` with the render settings of this project: no multisampling, a small shadow map
// (shadows are off) and an offscreen buffer of offwidth x offheight.
ModelPtr copy_render_model(const mjModel* model, int offwidth, int offheight);

// Scene flags of this project: shadows, reflections and skybox off (they cost, and the paper's
// 84 x 84 frames do not need them).
void apply_scene_flags(mjvScene* scene);

// An OSMesa context current on the thread that made it, with a window buffer of width x height
// (RGBA, bottom row first) and a MuJoCo render context for `model`. Use it only on that thread.
// With `levels`, one more MuJoCo render context per model given (the same scene at another
// vis.quality: render/lod.hpp), all in the same OpenGL context; mjr(k) is level k, mjr(0) the
// first. Only mjr(0) selects its framebuffer (mjr_setBuffer); the others draw into whatever is bound.
class GlContext {
 public:
  GlContext(const mjModel* model, int width, int height, Target target,
            const std::vector<const mjModel*>& levels = {});
  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  const mjrContext* mjr(int level = 0) const { return level == 0 ? &mjr_ : &extra_[size_t(level - 1)]; }
  int levels() const { return 1 + int(extra_.size()); }
  // Makes this context current on the calling thread if another one is (several renderers on
  // one thread); a no-op when it already is.
  void make_current();
  // Binds level k's own framebuffer of this context's target (e.g. its offscreen FBO), to draw
  // and read back with mjr(k).
  void select(int level);
  int width() const { return width_; }
  int height() const { return height_; }
  Target target() const { return target_; }
  const uint8_t* window_pixels() const { return window_.data(); }  // (height, width, 4), bottom row first

 private:
  int width_;
  int height_;
  Target target_;
  std::vector<uint8_t> window_;  // (height, width, 4)
  void* osmesa_ = nullptr;       // OSMesaContext
  mjrContext mjr_;
  std::vector<mjrContext> extra_;  // levels 1.. (never resized after construction)
};

}  // namespace hands::render
