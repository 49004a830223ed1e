// The mechanics the peg-insert-side tasks share (peg.xml + peg_box.xml): placing the peg and box,
// the reward, the success test and the scripted pick-rotate-insert expert. Each task file sets the
// TaskInfo (layout boxes, hand box, 4-D or 5-D action) and, where needed, the layout sampling.
#pragma once
#include "envs/task.hpp"

namespace hands::envs {

class PegTask : public Task {
 public:
  // `peg_yaw`: the peg's yaw about z at reset (0 = lying along x, head at -x). `near_peg_term`:
  // add the hard variant's 0.01 * near_peg reward term.
  PegTask(TaskInfo info, double peg_yaw, bool near_peg_term = false)
      : Task(std::move(info)), peg_yaw_(peg_yaw), near_peg_term_(near_peg_term) {}

  void bind(const mjModel* m) override;
  // Layout: pos[0] = peg (body origin), pos[1] = box (bottom centre).
  void place(const mjModel* m, mjData* d, const Layout& layout) const override;
  void begin_episode(const mjModel* m, const mjData* d, const Robot& robot,
                     EpisodeMemo& memo) const override;
  // The fork's reward, term by term (peg.cpp). The gripper action it needs is read from the
  // finger actuators' ctrl, which the batch sets to the action's gripper component.
  float reward(const mjModel* m, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override;
  bool success(const mjModel* m, const mjData* d, const Robot& robot) const override;
  void expert(const mjModel* m, const mjData* d, const Robot& robot, EpisodeMemo& memo,
              float* action) const override;

  Vec3 peg_head(const mjData* d) const;
  Vec3 peg_grasp(const mjData* d) const;
  Vec3 hole(const mjData* d) const;
  // |(head - hole) * (1, 2, 2)|: the success test's distance.
  double insertion_error(const mjData* d) const;
  // The fork's collision-box term: hamacher of the two prism tolerances of the head in front of
  // the box face, below and above the opening (1 away from them).
  double collision_boxes(const mjData* d) const;

 private:
  Vec3 peg_center(const mjData* d) const;
  // Yaw of the peg's tail-to-head axis reversed: 0 when the head points to -x.
  double peg_heading(const mjData* d) const;

  double peg_yaw_ = 0;
  bool near_peg_term_ = false;
  int peg_body_ = -1, peg_joint_ = -1, head_site_ = -1, tail_site_ = -1, grasp_site_ = -1;
  int box_mocap_ = -1, hole_site_ = -1;
  int prism_zero_[2] = {-1, -1}, prism_one_[2] = {-1, -1};
};

}  // namespace hands::envs
