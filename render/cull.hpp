// Frustum culling of a MuJoCo scene: llvmpipe transforms, lights and clips every vertex of every
// geom before it can tell a geom is off screen, and most of a frame's cost is that vertex work
// (render/README.md). A geom whose bounding sphere lies wholly outside the camera's view frustum
// draws no pixel, so dropping it before mjr_render leaves the image unchanged.
#pragma once
#include <mujoco/mujoco.h>

namespace hands::render {

// Copies the geoms of `scene` that may be visible from its camera, in their order, into `out`
// (room for scene->ngeom) and returns how many. aspect = viewport width / height.
int visible_geoms(mjvGeom* out, const mjvScene* scene, const mjModel* model, float aspect);

// Renders `scene` into `viewport` drawing only the geoms visible_geoms() keeps. scratch: room
// for scene->maxgeom geoms. The scene is left as it was.
void render_culled(mjrRect viewport, mjvScene* scene, const mjrContext* con, const mjModel* model,
                   mjvGeom* scratch);

}  // namespace hands::render
