#include "render/cull.hpp"

#include <cmath>

namespace hands::render {
namespace {

// Radius of a sphere about the geom's centre that holds all of it; < 0 when unknown or unbounded.
float bounding_radius(const mjvGeom& g, const mjModel* model) {
  const float* s = g.size;
  if (g.type == mjGEOM_PLANE) {
    return (s[0] > 0 && s[1] > 0) ? std::sqrt(s[0] * s[0] + s[1] * s[1]) : -1;
  }
  if (g.type == mjGEOM_HFIELD) return -1;
  // Model geoms: the compiler's bounding radius about the geom frame.
  if (g.objtype == mjOBJ_GEOM && g.objid >= 0 && g.objid < model->ngeom) {
    return float(model->geom_rbound[g.objid]);
  }
  // Decor geoms carry 3D scales: (r, r, half-length) for capsules and cylinders.
  switch (g.type) {
    case mjGEOM_CAPSULE:
      return std::fmax(s[0], s[1]) + s[2];
    case mjGEOM_SPHERE:
    case mjGEOM_ELLIPSOID:
    case mjGEOM_CYLINDER:
    case mjGEOM_BOX:
      return std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    default:  // meshes without a model geom, arrows, lines, labels, ...: never culled
      return -1;
  }
}

}  // namespace

int visible_geoms(mjvGeom* out, const mjvScene* scene, const mjModel* model, float aspect) {
  // The mono camera mjr_render uses: the average of the two eyes.
  const mjvGLCamera cam = mjv_averageCamera(&scene->camera[0], &scene->camera[1]);
  float f[3] = {cam.forward[0], cam.forward[1], cam.forward[2]};
  float u[3] = {cam.up[0], cam.up[1], cam.up[2]};
  const float fn = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  for (float& v : f) v /= fn;
  const float fu = f[0] * u[0] + f[1] * u[1] + f[2] * u[2];
  for (int i = 0; i < 3; ++i) u[i] -= fu * f[i];
  const float un = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  for (float& v : u) v /= un;
  const float r[3] = {f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]};

  // Frustum at distance near: y in [bottom, top], x in centre +- half width (set from the aspect
  // as mjr_render does). Widened by 10 % and radii by 5 % so rounding never culls a visible geom.
  const float n = cam.frustum_near;
  const float half_h = 0.5f * (cam.frustum_top - cam.frustum_bottom);
  const float mid_y = 0.5f * (cam.frustum_top + cam.frustum_bottom);
  const float half_w = 1.1f * half_h * aspect;
  const float yb = mid_y - 1.1f * half_h, yt = mid_y + 1.1f * half_h;
  const float xl = cam.frustum_center - half_w, xr = cam.frustum_center + half_w;
  // Side planes through the eye as unit normals (x, z) or (y, z) pointing out of the frustum.
  auto plane = [](float a, float b, float res[2]) {
    const float l = std::sqrt(a * a + b * b);
    res[0] = a / l;
    res[1] = b / l;
  };
  float top[2], bottom[2], right[2], left[2];
  plane(n, -yt, top);      // n*y - yt*z > 0: above
  plane(-n, yb, bottom);   // -n*y + yb*z > 0: below
  plane(n, -xr, right);
  plane(-n, xl, left);

  int count = 0;
  for (int i = 0; i < scene->ngeom; ++i) {
    const mjvGeom& g = scene->geoms[i];
    const float rad = bounding_radius(g, model);
    bool keep = true;
    if (rad >= 0) {
      const float d[3] = {g.pos[0] - cam.pos[0], g.pos[1] - cam.pos[1], g.pos[2] - cam.pos[2]};
      const float z = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
      const float y = d[0] * u[0] + d[1] * u[1] + d[2] * u[2];
      const float x = d[0] * r[0] + d[1] * r[1] + d[2] * r[2];
      const float rr = 1.05f * rad + 1e-4f;
      keep = z + rr >= cam.frustum_near && z - rr <= cam.frustum_far &&
             top[0] * y + top[1] * z <= rr && bottom[0] * y + bottom[1] * z <= rr &&
             right[0] * x + right[1] * z <= rr && left[0] * x + left[1] * z <= rr;
    }
    if (keep) out[count++] = g;
  }
  return count;
}

void render_culled(mjrRect viewport, mjvScene* scene, const mjrContext* con, const mjModel* model,
                   mjvGeom* scratch) {
  const float aspect = float(viewport.width) / float(viewport.height);
  mjvGeom* all = scene->geoms;
  const int nall = scene->ngeom;
  scene->ngeom = visible_geoms(scratch, scene, model, aspect);
  scene->geoms = scratch;
  mjr_render(viewport, scene, con);
  scene->geoms = all;
  scene->ngeom = nall;
}

}  // namespace hands::render
