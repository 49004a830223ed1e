// The cube suite's table textures, made by this project (the authors drew theirs from DTD, whose
// exact 5 + 20 images cannot be recovered: CUBE.md section 4). Texture 0 is the default light wood
// (table.png's mean colour (211, 186, 154)); 1..5 are the texture shift's train set, 6..25 its
// held-out set. Each is one of seven procedural families (wood grain, stripes, checks, noise,
// blobs, dots, waves) with its own palette and scale, stretched once over the table top.
#pragma once
#include <mujoco/mujoco.h>

namespace hands::envs {

constexpr int kNumTableTextures = 25;  // besides the default wood
constexpr int kNumTrainTextures = 5;

// The family of texture k (1..25): 0 wood, 1 stripes, 2 checks, 3 noise, 4 blobs, 5 dots, 6 waves.
int table_texture_family(int k);
// Writes the pixels of textures "table_tex0" .. "table_tex25" of the model (each 2D, RGB).
void write_table_textures(mjModel* m);

}  // namespace hands::envs
