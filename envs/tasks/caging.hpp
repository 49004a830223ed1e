// The gripper-caging reward of the authors' Meta-World fork (SawyerXYZEnv._gripper_caging_reward),
// which their peg tasks (and other v2 tasks) use as the "object grasped" term. Re-derived from
// the fork's definition:
//
//   caging_y   = hamacher over both pads of tolerance(|pad_y - obj_y|, (obj_radius, pad_thresh),
//                margin = | |pad_y - obj_init_y| - pad_thresh |)
//                (pads right where the object will be squeezed score 1; the margin moves with the
//                pad, so before contact the term is nearly binary)
//   caging_xz  = tolerance(|tcp_xz - obj_xz|, (0, xz_thresh), margin = |obj_init_xz - tcp_init_xz|
//                - xz_thresh)
//   caging     = hamacher(caging_y, caging_xz)
//   gripping   = clip(action_gripper, 0, effort) / effort if caging > 0.97, else 0
//   result     = hamacher(caging, gripping), then
//                high density:   (result + caging) / 2
//                medium density: (result + tolerance(|obj - tcp|, (0, reach_radius),
//                                 margin = | |obj_init - tcp_init| - reach_radius |)) / 2
//
// "obj" is the point the task grasps (the peg's peg_grasp site), "obj_init" the object's position
// when the episode was laid out (the fork passes obj_init_pos, the placed body origin), "tcp_init"
// the fingertip midpoint at reset, and the pads the centres of the two finger pads
// (Robot::left_pad / right_pad; the fork uses the pad bodies' centres of mass).
#pragma once
#include <algorithm>

#include "envs/reward.hpp"
#include "envs/task.hpp"

namespace hands::envs {

struct CagingParams {
  enum class Density { Plain, Medium, High };
  double obj_radius = 0;          // lower bound of a pad's y distance to the object
  double pad_success_thresh = 0;  // upper bound of a pad's y distance to the object
  double object_reach_radius = 0; // tcp-object radius of the medium-density reach term
  double xz_thresh = 0;           // tcp-object xz radius
  double desired_gripper_effort = 1.0;
  Density density = Density::Plain;
};

struct CagingInputs {
  Vec3 left_pad, right_pad, tcp;
  Vec3 obj, obj_init, tcp_init;
  double gripper_action = 0;  // the last action's gripper component (+1 closes)
};

inline double gripper_caging_reward(const CagingInputs& in, const CagingParams& p) {
  const double pad_y[2] = {in.left_pad[1], in.right_pad[1]};
  double caging_lr[2];
  for (int i = 0; i < 2; ++i) {
    const double to_obj = std::abs(pad_y[i] - in.obj[1]);
    const double to_init = std::abs(pad_y[i] - in.obj_init[1]);
    caging_lr[i] = tolerance(to_obj, p.obj_radius, p.pad_success_thresh,
                             std::abs(to_init - p.pad_success_thresh));
  }
  const double caging_y = hamacher(caging_lr[0], caging_lr[1]);

  const double xz_margin =
      std::hypot(in.obj_init[0] - in.tcp_init[0], in.obj_init[2] - in.tcp_init[2]) - p.xz_thresh;
  const double caging_xz =
      tolerance(std::hypot(in.tcp[0] - in.obj[0], in.tcp[2] - in.obj[2]), 0, p.xz_thresh, xz_margin);

  const double closed = std::clamp(in.gripper_action, 0.0, p.desired_gripper_effort) /
                        p.desired_gripper_effort;
  const double caging = hamacher(caging_y, caging_xz);
  const double gripping = caging > 0.97 ? closed : 0.0;
  double r = hamacher(caging, gripping);
  switch (p.density) {
    case CagingParams::Density::High: r = 0.5 * (r + caging); break;
    case CagingParams::Density::Medium: {
      const double reach_margin =
          std::abs(distance(in.obj_init, in.tcp_init) - p.object_reach_radius);
      r = 0.5 * (r + tolerance(distance(in.obj, in.tcp), 0, p.object_reach_radius, reach_margin));
      break;
    }
    case CagingParams::Density::Plain: break;
  }
  return r;
}

}  // namespace hands::envs
