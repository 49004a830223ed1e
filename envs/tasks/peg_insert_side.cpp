// peg-insert-side (Meta-World v2 "peg-insert-side-v2"): pick up the peg and insert its head into
// the hole in the box's side. Layout: pos[0] = peg, narrow (0.05, 0.55)-(0.15, 0.65), wide
// (0, 0.5)-(0.2, 0.7), z 0.02; pos[1] = box, narrow (-0.325, 0.5)-(-0.275, 0.6), wide
// (-0.35, 0.4)-(-0.25, 0.7). Success: |(head - hole) * (1, 2, 2)| <= 0.07, hole = box + (0.03, 0,
// 0.13).
//
// Also the two rotation variants of the paper's Appendix D, with a 5-D action (a[3] = yaw):
// "peg-insert-side-rot-gripper" starts the gripper turned 90 degrees; "peg-insert-side-rot-peg"
// starts the peg turned 90 degrees about z and adds the hand quaternion to proprioception. The
// authors' peg (inertia 1e5, peg.xml) cannot be turned by any grip, so rot-peg's peg has the inertia
// of its own geometry; the other three keep the reference's 1e5.
#include <cmath>

#include "envs/tasks/peg.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

TaskInfo peg_insert_side_info() {
  TaskInfo t;
  t.name = "peg-insert-side";
  t.asset = "peg_insert_side.xml";
  t.observability = Observability::Moderate;
  t.hand_init = {0.0, 0.6, 0.2};
  t.objects = {{"peg", {{0.05, 0.55, 0.02}, {0.15, 0.65, 0.02}}, {{0.0, 0.5, 0.02}, {0.2, 0.7, 0.02}}},
               {"box", {{-0.325, 0.5, -0.001}, {-0.275, 0.6, 0.001}},
                {{-0.35, 0.4, -0.001}, {-0.25, 0.7, 0.001}}}};
  return t;
}

}  // namespace

std::unique_ptr<Task> make_peg_insert_side() {
  return std::make_unique<PegTask>(peg_insert_side_info(), 0.0);
}

std::unique_ptr<Task> make_peg_insert_side_rot_gripper() {
  TaskInfo t = peg_insert_side_info();
  t.name = "peg-insert-side-rot-gripper";
  t.action_dim = 5;
  t.hand_init_yaw = M_PI / 2;
  t.notes = "5-D action (a[3] = yaw); the gripper starts turned 90 degrees";
  return std::make_unique<PegTask>(t, 0.0);
}

std::unique_ptr<Task> make_peg_insert_side_rot_peg() {
  TaskInfo t = peg_insert_side_info();
  t.name = "peg-insert-side-rot-peg";
  // The one peg scene whose peg the gripper can turn (peg_insert_side_rot_peg.xml).
  t.asset = "peg_insert_side_rot_peg.xml";
  t.action_dim = 5;
  t.proprio_dim = 8;
  t.notes = "5-D action (a[3] = yaw); the peg starts turned 90 degrees (and can be turned: geometric "
             "inertia, not the reference's 1e5); p adds the hand quaternion";
  return std::make_unique<PegTask>(t, M_PI / 2);
}

}  // namespace hands::envs
