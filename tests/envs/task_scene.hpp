// One env of a task for the task tests, reset the way Batch resets it (arm settled at hand_init
// with the fingers open, the layout placed, a 10 env-step hold), with direct access to its state.
#pragma once
#include <mujoco/mujoco.h>

#include <memory>
#include <string>

#include "envs/task.hpp"

namespace hands::envs::test {

class TaskScene {
 public:
  static constexpr int kFrameSkip = 5;

  TaskScene(const std::string& task, const Layout& layout) : task_(make_task(task)) {
    m_ = load_model(*task_);
    robot_.bind(m_);
    task_->bind(m_);
    d_ = mj_makeData(m_);
    for (int j = 0; j < 9; ++j) d_->qpos[robot_.arm_qpos[j]] = m_->qpos_spring[robot_.arm_qpos[j]];
    hold_hand(task_->info().hand_init, -1.f, 4000);
    task_->place(m_, d_, layout);
    hold_hand(task_->info().hand_init, -1.f, 10 * kFrameSkip);
    task_->begin_episode(m_, d_, robot_, memo_);
  }
  ~TaskScene() {
    mj_deleteData(d_);
    mj_deleteModel(m_);
  }
  TaskScene(const TaskScene&) = delete;
  TaskScene& operator=(const TaskScene&) = delete;

  // Holds the mocap at `hand` (yaw 0) with gripper command `grip` for `steps` physics steps.
  void hold_hand(const Vec3& hand, float grip, int steps) {
    for (int k = 0; k < 3; ++k) d_->mocap_pos[3 * robot_.mocap + k] = hand[k];
    d_->mocap_quat[4 * robot_.mocap] = 1;
    for (int k = 1; k < 4; ++k) d_->mocap_quat[4 * robot_.mocap + k] = 0;
    set_grip(grip);
    step(steps);
  }
  void set_grip(float grip) {
    d_->ctrl[robot_.finger_ctrl[0]] = grip;
    d_->ctrl[robot_.finger_ctrl[1]] = grip;
  }
  void step(int n) {
    for (int s = 0; s < n; ++s) mj_step(m_, d_);
    mj_forward(m_, d_);
  }
  double reward() const { return task_->reward(m_, d_, robot_, memo_); }
  bool success() const { return task_->success(m_, d_, robot_); }

  const mjModel* m() const { return m_; }
  mjData* d() { return d_; }
  const mjData* d_const() const { return d_; }
  const Robot& robot() const { return robot_; }
  const EpisodeMemo& memo() const { return memo_; }

 protected:
  std::unique_ptr<Task> task_;
  mjModel* m_ = nullptr;
  mjData* d_ = nullptr;
  Robot robot_;
  EpisodeMemo memo_;
};

}  // namespace hands::envs::test
