#include "render/image_renderer.hpp"

#include "render/cull.hpp"

namespace hands::render {
namespace {
constexpr int kMaxGeoms = 2000;
}  // namespace

ImageRenderer::ImageRenderer(const mjModel* model, int width, int height, bool cull, LodConfig lod)
    : width_(width),
      height_(height),
      cull_(cull),
      model_(copy_render_model(model, width, height)),
      rgb_(size_t(width) * height * 3) {
  if (lod.enabled && lod.flat_planes && planes_may_be_flat(model_.get())) flatten_planes(model_.get());
  lod_ = LodModels(model_.get(), width, height, lod);
  gl_ = std::make_unique<GlContext>(model_.get(), 1, 1, Target::kOffscreen, lod_.levels());
  mjv_defaultScene(&scene_);
  mjv_makeScene(model_.get(), &scene_, kMaxGeoms);
  visible_.resize(kMaxGeoms);
  apply_scene_flags(&scene_);
  mjv_defaultOption(&option_);
  mjv_defaultPerturb(&perturb_);
}

ImageRenderer::~ImageRenderer() { mjv_freeScene(&scene_); }

void ImageRenderer::render(uint8_t* out, mjData* data, int camera) {
  gl_->make_current();
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = camera;
  mjv_updateScene(model_.get(), data, &option_, &perturb_, &cam, mjCAT_ALL, &scene_);
  if (decorate_) decorate_(data, &scene_);
  const mjrRect viewport{0, 0, width_, height_};
  const int level = lod_.level_of.at(size_t(camera));
  const mjrContext* con = gl_->mjr(level);
  if (gl_->levels() > 1) gl_->select(level);  // each level reads back its own offscreen buffer
  if (cull_) {
    render_culled(viewport, &scene_, con, model_.get(), visible_.data());
  } else {
    mjr_render(viewport, &scene_, con);
  }
  mjr_readPixels(rgb_.data(), nullptr, viewport, con);

  // (H, W, 3) bottom row first -> (3, H, W) top row first.
  const size_t plane = size_t(width_) * height_;
  for (int y = 0; y < height_; ++y) {
    const uint8_t* src = rgb_.data() + size_t(height_ - 1 - y) * width_ * 3;
    uint8_t* dst = out + size_t(y) * width_;
    for (int x = 0; x < width_; ++x) {
      dst[x] = src[3 * x];
      dst[plane + x] = src[3 * x + 1];
      dst[2 * plane + x] = src[3 * x + 2];
    }
  }
}

}  // namespace hands::render
