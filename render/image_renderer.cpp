#include "render/image_renderer.hpp"

#include "render/cull.hpp"

namespace hands::render {
namespace {
constexpr int kMaxGeoms = 2000;
}  // namespace

ImageRenderer::ImageRenderer(const mjModel* model, int width, int height, bool cull)
    : width_(width),
      height_(height),
      cull_(cull),
      model_(copy_render_model(model, width, height)),
      rgb_(size_t(width) * height * 3) {
  gl_ = std::make_unique<GlContext>(model_.get(), 1, 1, Target::kOffscreen);
  mjv_defaultScene(&scene_);
  mjv_makeScene(model_.get(), &scene_, kMaxGeoms);
  visible_.resize(kMaxGeoms);
  apply_scene_flags(&scene_);
  mjv_defaultOption(&option_);
  mjv_defaultPerturb(&perturb_);
}

ImageRenderer::~ImageRenderer() { mjv_freeScene(&scene_); }

void ImageRenderer::render(uint8_t* out, mjData* data, int camera) {
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = camera;
  mjv_updateScene(model_.get(), data, &option_, &perturb_, &cam, mjCAT_ALL, &scene_);
  if (decorate_) decorate_(data, &scene_);
  const mjrRect viewport{0, 0, width_, height_};
  if (cull_) {
    render_culled(viewport, &scene_, gl_->mjr(), model_.get(), visible_.data());
  } else {
    mjr_render(viewport, &scene_, gl_->mjr());
  }
  mjr_readPixels(rgb_.data(), nullptr, viewport, gl_->mjr());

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
