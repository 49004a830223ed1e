#include "render/context.hpp"

#include <GL/osmesa.h>

#include <atomic>
#include <cstdlib>
#include <mutex>
#include <string>

#include "core/error.hpp"

namespace hands::render {
namespace {

// Context creation is serialised: MuJoCo fills process-wide GL function pointers in
// mjr_makeContext, and Mesa reads LP_NUM_THREADS when the first context is made.
std::mutex g_create_mutex;
std::atomic<bool> g_context_made{false};

}  // namespace

bool set_llvmpipe_threads(int threads) {
  std::lock_guard lock(g_create_mutex);
  if (g_context_made.load()) return false;
  setenv("LP_NUM_THREADS", std::to_string(threads).c_str(), 1);
  return true;
}

int llvmpipe_threads() {
  const char* v = std::getenv("LP_NUM_THREADS");
  return v ? std::atoi(v) : kDefaultLlvmpipeThreads;
}

ModelPtr copy_render_model(const mjModel* model, int offwidth, int offheight) {
  ModelPtr copy(mj_copyModel(nullptr, model));
  if (!copy) throw Error("render: mj_copyModel failed");
  copy->vis.global.offwidth = offwidth;
  copy->vis.global.offheight = offheight;
  copy->vis.quality.offsamples = 0;
  copy->vis.quality.shadowsize = 64;
  return copy;
}

void apply_scene_flags(mjvScene* scene) {
  scene->flags[mjRND_SHADOW] = 0;
  scene->flags[mjRND_REFLECTION] = 0;
  scene->flags[mjRND_SKYBOX] = 0;
}

GlContext::GlContext(const mjModel* model, int width, int height, Target target,
                     const std::vector<const mjModel*>& levels)
    : width_(width), height_(height), target_(target), window_(size_t(width) * height * 4) {
  std::lock_guard lock(g_create_mutex);
  if (!g_context_made.load()) {
    setenv("LP_NUM_THREADS", std::to_string(kDefaultLlvmpipeThreads).c_str(), 0);
  }
  OSMesaContext ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  if (!ctx) throw Error("render: OSMesaCreateContextExt failed");
  g_context_made.store(true);
  if (!OSMesaMakeCurrent(ctx, window_.data(), GL_UNSIGNED_BYTE, width, height)) {
    OSMesaDestroyContext(ctx);
    throw Error("render: OSMesaMakeCurrent failed for a " + std::to_string(width) + " x " +
                std::to_string(height) + " buffer");
  }
  osmesa_ = ctx;
  mjr_defaultContext(&mjr_);
  mjr_makeContext(model, &mjr_, mjFONTSCALE_50);
  mjr_setBuffer(target == Target::kWindow ? mjFB_WINDOW : mjFB_OFFSCREEN, &mjr_);
  if (mjr_.currentBuffer != (target == Target::kWindow ? mjFB_WINDOW : mjFB_OFFSCREEN)) {
    mjr_freeContext(&mjr_);
    OSMesaDestroyContext(ctx);
    throw Error("render: MuJoCo could not select the requested framebuffer");
  }
  extra_.resize(levels.size());
  for (size_t k = 0; k < levels.size(); ++k) {
    mjr_defaultContext(&extra_[k]);
    mjr_makeContext(levels[k], &extra_[k], mjFONTSCALE_50);
  }
  // Making a context may bind its own buffers: select level 0's again.
  if (!levels.empty()) mjr_setBuffer(target == Target::kWindow ? mjFB_WINDOW : mjFB_OFFSCREEN, &mjr_);
}

void GlContext::make_current() {
  auto* ctx = static_cast<OSMesaContext>(osmesa_);
  if (OSMesaGetCurrentContext() == ctx) return;
  if (!OSMesaMakeCurrent(ctx, window_.data(), GL_UNSIGNED_BYTE, width_, height_)) {
    throw Error("render: OSMesaMakeCurrent failed");
  }
}

void GlContext::select(int level) {
  mjrContext* con = level == 0 ? &mjr_ : &extra_.at(size_t(level - 1));
  mjr_setBuffer(target_ == Target::kWindow ? mjFB_WINDOW : mjFB_OFFSCREEN, con);
}

GlContext::~GlContext() {
  for (mjrContext& c : extra_) mjr_freeContext(&c);
  mjr_freeContext(&mjr_);
  OSMesaDestroyContext(static_cast<OSMesaContext>(osmesa_));
}

}  // namespace hands::render
