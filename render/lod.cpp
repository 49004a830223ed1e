#include "render/lod.hpp"

#include <algorithm>
#include <cmath>

#include "core/error.hpp"

namespace hands::render {
namespace {

constexpr int kMinSlices = 4;
constexpr int kMinStacks = 2;

bool is_round(int type) {
  return type == mjGEOM_SPHERE || type == mjGEOM_CAPSULE || type == mjGEOM_CYLINDER || type == mjGEOM_ELLIPSOID;
}

// A body that never moves: no joint and no mocap body from it up to the world.
bool body_static(const mjModel* m, int b) {
  for (int x = b; x > 0; x = m->body_parentid[x]) {
    if (m->body_jntnum[x] > 0 || m->body_mocapid[x] >= 0) return false;
  }
  return true;
}

}  // namespace

Quality model_quality(const mjModel* model) {
  return {model->vis.quality.numslices, model->vis.quality.numstacks, model->vis.quality.numquads};
}

Quality camera_quality(const mjModel* model, int cam, int width, int height, const LodConfig& lod) {
  const Quality full = model_quality(model);
  if (!lod.enabled || !lod.tessellation) return full;
  if (cam < 0 || cam >= model->ncam) throw Error("render: camera id " + std::to_string(cam) + " out of range");
  if (!(lod.max_error_px > 0)) throw Error("render: lod max_error_px must be > 0");
  // A camera that moves (the wrist camera) comes close to anything: the model's quality.
  if (model->cam_mode[cam] != mjCAMLIGHT_FIXED || !body_static(model, model->cam_bodyid[cam])) return full;

  mjData* d = mj_makeData(model);
  if (!d) throw Error("render: mj_makeData failed");
  mj_forward(model, d);
  const double* p = d->cam_xpos + 3 * cam;
  const double* r = d->cam_xmat + 9 * cam;  // columns: right, up, backward (MuJoCo cameras look along -z)
  const double tan_y = std::tan(0.5 * model->cam_fovy[cam] * mjPI / 180.0);
  const double tan_x = tan_y * double(width) / double(height);
  const double focal_px = 0.5 * double(height) / tan_y;
  const double znear = model->vis.map.znear * model->stat.extent;
  // Largest radius in pixels of a round geom in view: its radius over its nearest depth.
  double max_px = 0;
  for (int g = 0; g < model->ngeom; ++g) {
    if (!is_round(model->geom_type[g]) || model->geom_group[g] > 2 || model->geom_rgba[4 * g + 3] == 0) continue;
    const double* x = d->geom_xpos + 3 * g;
    const double v[3] = {x[0] - p[0], x[1] - p[1], x[2] - p[2]};
    const double cx = v[0] * r[0] + v[1] * r[3] + v[2] * r[6];
    const double cy = v[0] * r[1] + v[1] * r[4] + v[2] * r[7];
    const double cz = -(v[0] * r[2] + v[1] * r[5] + v[2] * r[8]);
    const double rb = model->geom_rbound[g];
    if (cz + rb < znear || std::fabs(cx) > cz * tan_x + rb * 1.5 || std::fabs(cy) > cz * tan_y + rb * 1.5) continue;
    const double* s = model->geom_size + 3 * g;
    const double radius = model->geom_type[g] == mjGEOM_ELLIPSOID ? std::max({s[0], s[1], s[2]}) : s[0];
    const double depth = std::max(cz - radius, znear);
    max_px = std::max(max_px, radius * focal_px / depth);
  }
  mj_deleteData(d);

  // Sagitta of n slices: r (1 - cos(pi / n)) <= max_error_px; stacks span half the angle.
  int slices = kMinSlices;
  if (max_px > lod.max_error_px) {
    slices = int(std::ceil(mjPI / std::acos(1.0 - double(lod.max_error_px) / max_px)));
  }
  Quality q = full;
  q.numslices = std::clamp(slices, std::min(kMinSlices, full.numslices), full.numslices);
  q.numstacks = std::clamp((q.numslices + 1) / 2, std::min(kMinStacks, full.numstacks), full.numstacks);
  return q;
}

bool planes_may_be_flat(const mjModel* model) {
  // A scene may opt out with <custom><numeric name="hands_flat_planes" data="0"/></custom>: the
  // cube scene does, because one cell for its floor changed the hand camera's image (46.8 dB) for
  // a reason the light rule below does not catch.
  const int opt = mj_name2id(model, mjOBJ_NUMERIC, "hands_flat_planes");
  if (opt >= 0 && model->numeric_size[opt] > 0 && model->numeric_data[model->numeric_adr[opt]] == 0) return false;
  for (int i = 0; i < model->nlight; ++i) {
    if (!model->light_directional[i]) return false;
  }
  return true;
}

void flatten_planes(mjModel* model) {
  for (int g = 0; g < model->ngeom; ++g) {
    if (model->geom_type[g] != mjGEOM_PLANE) continue;
    double* s = model->geom_size + 3 * g;
    // A finite plane: one cell of its whole size. An infinite one (size 0) is drawn to zfar.
    const double extent = (s[0] > 0 && s[1] > 0) ? 2 * std::max(s[0], s[1])
                                                 : 2 * model->vis.map.zfar * model->stat.extent;
    s[2] = std::max(s[2], extent);
  }
}

LodModels::LodModels(const mjModel* base, int width, int height, const LodConfig& lod,
                     const std::vector<int>& cameras) {
  models.push_back(mj_copyModel(nullptr, base));
  if (!models[0]) throw Error("render: mj_copyModel failed");
  std::vector<Quality> qualities = {model_quality(base)};
  level_of.assign(base->ncam, 0);
  std::vector<int> cams = cameras;
  if (cams.empty()) {
    for (int cam = 0; cam < base->ncam; ++cam) cams.push_back(cam);
  }
  for (int cam : cams) {
    const Quality q = camera_quality(base, cam, width, height, lod);
    auto it = std::find(qualities.begin(), qualities.end(), q);
    if (it == qualities.end()) {
      qualities.push_back(q);
      mjModel* m = mj_copyModel(nullptr, base);
      if (!m) throw Error("render: mj_copyModel failed");
      m->vis.quality.numslices = q.numslices;
      m->vis.quality.numstacks = q.numstacks;
      m->vis.quality.numquads = q.numquads;
      models.push_back(m);
      it = qualities.end() - 1;
    }
    level_of.at(size_t(cam)) = int(it - qualities.begin());
  }
}

LodModels::~LodModels() {
  for (mjModel* m : models) mj_deleteModel(m);
}

LodModels& LodModels::operator=(LodModels&& o) noexcept {
  std::swap(models, o.models);
  std::swap(level_of, o.level_of);
  return *this;
}

}  // namespace hands::render
