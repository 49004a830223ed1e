// A task: what the world holds, how its layouts are drawn (train = "narrow", test = "wide" minus
// "narrow"), its dense reward in [0, 10], its success test and a scripted expert acting on
// privileged state. A Task is immutable after bind(); everything that changes lives in mjData and
// in the per-env EpisodeMemo the batch owns.
#pragma once
#include <mujoco/mujoco.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.hpp"

namespace hands::envs {

using Vec3 = std::array<double, 3>;

enum class Split { Train, Test };
enum class Observability { High, Moderate, Low };
const char* to_string(Observability o);
const char* to_string(Split s);

struct Box3 {
  Vec3 lo, hi;
  bool contains_xy(const Vec3& p) const {
    return p[0] >= lo[0] && p[0] <= hi[0] && p[1] >= lo[1] && p[1] <= hi[1];
  }
  Vec3 sample(Rng& rng) const;
};

// One object's train and test boxes, as FACTS.md section 3 tabulates them.
struct ObjectBoxes {
  std::string name;
  Box3 narrow, wide;
};

// How an action moves the robot. MetaWorld: FACTS.md section 1 (mocap += 0.01 a inside the hand
// box, the Workspace boundary, gripper ctrl = a). EndEffector: the cube suite's (CUBE.md section 1),
// implemented by the task's apply_action: the grasp point's target moves by action_scale a[0:3],
// the gripper width by 0.05 a[3].
enum class Control { MetaWorld, EndEffector };

struct TaskInfo {
  std::string name;         // e.g. "button-press"
  std::string asset;        // MJCF file in envs/assets, e.g. "button_press.xml"
  Observability observability = Observability::High;
  Vec3 hand_init{0, 0.6, 0.2};
  Vec3 hand_low{-0.5, 0.40, 0.05}, hand_high{0.5, 1.0, 0.5};
  int action_dim = 4;       // 3 position deltas (+ yaw) + gripper
  int proprio_dim = 4;      // hand position (3) + gripper opening (1) (+ hand quaternion)
  int episode_steps = 250;  // agent steps per episode
  double hand_init_yaw = 0; // radians about world z at reset (rotation variant a)
  Control control = Control::MetaWorld;
  int frame_skip = 5;       // physics steps per env step (BatchConfig::frame_skip 0 = this)
  int reset_hold_steps = 10;  // env steps of settling at reset (BatchConfig 0 = this)
  double open_grip_ctrl = -1;  // finger ctrl that holds the gripper open at reset
  // Reward of an agent step = sum_r repeat_discount^r reward_r (Meta-World: a plain sum; the
  // cube suite: the authors' DrQ ActionRepeatWrapper's r1 + 0.99 r2).
  double repeat_discount = 1.0;
  // The episode ends at the first env step whose success test holds (the cube suite's gym env
  // returns terminated = success); otherwise only at the time limit.
  bool terminate_on_success = false;
  std::vector<ObjectBoxes> objects;
  std::string notes;        // coin flips, locks and minimum distances, for `hands tasks`
};

// Where the objects go in one episode: up to five positions and one discrete choice, plus the
// cube suite's per-env shift: the table height offset, the table texture (0 = the default wood,
// 1..25 the texture shift's) and the distractor colours (-1 = no distractor in that slot).
struct Layout {
  std::array<Vec3, 5> pos{};
  int flip = 0;
  int texture = 0;
  double z_shift = 0;
  std::array<int, 3> distractor_colour{-1, -1, -1};
};

// A named distribution of layouts: Meta-World's "train" and "test", or one of the cube suite's
// shifts ("height-0.10", "distractors-red", ...), each drawn from (split, shift).
struct Distribution {
  std::string name;
  Split split = Split::Train;
  std::string shift;
  // A test distribution the agent never trained on: counted in test_success and in Table 1's pool.
  // False for the train distribution and for the cube suite's distractors-mix, which the authors'
  // DrQ evaluates again as a 7th distractor test although it is the family's training set.
  bool ood = false;
  // The seed of the first fixed layout (fixed_layouts: seeds first_layout .. + count - 1): 0 for
  // train and test; kValidationFirstLayout for a validation sample of the test distribution.
  uint64_t first_layout = 0;
};

// Meta-World's validation layouts (`hands train validation=1`): the test distribution drawn from
// seeds 1000 .. 1000 + n - 1, disjoint from the 20 test layouts (seeds 0 .. 19), for tuning on "a
// validation sample from the test distribution" as the paper tuned beta_3 and alpha_3.
constexpr uint64_t kValidationFirstLayout = 1000;
Distribution validation_distribution();

// Per-episode values a reward or expert keeps (initial distances, expert phase).
struct EpisodeMemo {
  std::array<double, 8> v{};
  int phase = 0;
};

// The reach of the authors' Sawyer at the far side of the table (AUDIT-TASKS.md section 1): its
// right_j1 limit (-3.8 .. -0.5) keeps the upper arm raised, so low targets far from the base are
// out of reach; the hand stops short and rises, and a target further out still drags it a little
// further (the joints and the weld are soft). Our arm has no such limit of its own, so the batch
// passes the mocap target through this boundary, measured on the reference: about a circle of
// radius `tube_radius` around a point `tube_rho` out from a vertical axis at (0, axis_y) and
// `tube_z` high, the target moves to the boundary along that circle's radius, plus `give` of the
// distance it lay beyond. Fitted to the audit's table of reached hand positions and its reach-hard
// straight-line results (far-side goals x <= -0.4 missed by 0.064 / 0.093, the rest reached).
struct Workspace {
  double axis_y = -0.37, tube_rho = 0.38, tube_z = 0.39, tube_radius = 0.895, give = 0.18;
  // Where the hand is sent for a commanded (hand-box clipped) target.
  Vec3 reachable(const Vec3& commanded) const;
  // The commanded target that reachable() maps to `target` (its inverse).
  Vec3 commanded(const Vec3& target) const;
};

// Handles of the robot every scene shares (arm.xml).
struct Robot {
  int hand_body = -1, mocap = -1, right_tip = -1, left_tip = -1;
  int right_pad_geom = -1, left_pad_geom = -1;
  int arm_qpos[9] = {};  // qpos address of the 7 arm joints + 2 fingers
  int arm_dof[9] = {};   // their dof (qvel) address
  int finger_ctrl[2] = {};

  void bind(const mjModel* m);
  Vec3 hand(const mjData* d) const;
  Vec3 tcp(const mjData* d) const;  // midpoint of the fingertips
  double opening(const mjData* d) const;  // clip(|right - left| / 0.1, 0, 1), 1 = open
  // Centres of the finger pads (Meta-World's `leftpad` / `rightpad`, which its caging rewards use).
  Vec3 right_pad(const mjData* d) const;
  Vec3 left_pad(const mjData* d) const;
};

class Task {
 public:
  explicit Task(TaskInfo info) : info_(std::move(info)) {}
  virtual ~Task() = default;
  const TaskInfo& info() const { return info_; }

  // Looks up the task's object ids in a freshly loaded model.
  virtual void bind(const mjModel* m) = 0;
  // Draws one layout; Test layouts are drawn from the wide boxes until no object lies in its
  // narrow box.
  virtual Layout sample_layout(Rng& rng, Split split) const;
  // Draws one layout of a named shift (see shifts()); "" is sample_layout(rng, split). A task
  // without shifts refuses any other name (ArgError on "shift").
  virtual Layout sample_layout(Rng& rng, Split split, const std::string& shift) const;
  // One layout of an evaluation's fresh episodes (fresh_eval_layouts()): `slot` counts the
  // distribution's evaluation episodes over the run (evaluation * count + i), so a task can cycle
  // a discrete choice through every value (the cube suite's table textures). The default draws.
  virtual Layout sample_eval_layout(Rng& rng, Split split, const std::string& shift, int64_t /*slot*/) const {
    return sample_layout(rng, split, shift);
  }
  // Whether evaluations draw fresh layouts each time (the cube suite, as the authors' envs do) or
  // reuse fixed_layouts() (Meta-World's 20 fixed test layouts, FACTS.md section 3).
  virtual bool fresh_eval() const { return false; }
  // The shift names sample_layout accepts besides "" (the cube suite's; none for Meta-World).
  virtual std::vector<std::string> shifts() const { return {}; }
  // The distributions a run trained on (split train, `shift`) is evaluated on, its own first:
  // Meta-World's train and test; the cube suite's train and each test distribution of the shift's
  // family (CUBE.md sections 2 and 4).
  virtual std::vector<Distribution> eval_distributions(const std::string& shift) const;
  // Called once on a freshly loaded model (procedural textures, per-task constants).
  virtual void prepare_model(mjModel*) const {}
  // Where the hand (mocap) is held during the reset: hand_init, or the cube suite's sampled EE start.
  virtual Vec3 hand_start(const Layout&) const { return info_.hand_init; }
  // Control::EndEffector: applies one env step's action (clipped to [-1, 1]) to the state, called
  // before each of the env step's `substeps` physics steps (substep = 0 .. substeps-1), so a target
  // can move smoothly through the step as the authors' per-substep IK target does. `drift` scales
  // the task's model of the authors' idle end-effector drift (BatchConfig::drift: 1 = theirs, 0 =
  // a clean arm that holds still at a = 0).
  virtual void apply_action(const mjModel*, mjData*, const Robot&, const float*, int /*substep*/,
                            int /*substeps*/, double /*drift*/) const {}
  // The reward of one env step; a task with a running term (the cube's lift progress) updates it
  // in `memo`. The default is reward().
  virtual float step_reward(const mjModel* m, const mjData* d, const Robot& robot,
                            EpisodeMemo& memo) const {
    return reward(m, d, robot, memo);
  }
  // Proprioception (proprio_dim values). The default is Meta-World's: hand position + opening
  // (+ hand quaternion for 8-D).
  virtual void proprio(const mjModel* m, const mjData* d, const Robot& robot, float* p) const;
  // Per-env looks the model cannot hold (the table texture, the distractors' colours), applied
  // to the scene after mjv_updateScene; nothing for Meta-World tasks.
  virtual void decorate_scene(const mjModel*, const mjData*, mjvScene*) const {}
  // True if every object of the layout lies in its narrow box (x and y).
  virtual bool in_narrow(const Layout& layout) const;
  // Writes the layout into the state (mocap poses of fixtures, free-joint poses of loose objects).
  virtual void place(const mjModel* m, mjData* d, const Layout& layout) const = 0;
  // Called once the reset settled: records the initial distances the reward's margins use.
  virtual void begin_episode(const mjModel* m, const mjData* d, const Robot& robot,
                             EpisodeMemo& memo) const = 0;
  virtual float reward(const mjModel* m, const mjData* d, const Robot& robot,
                       const EpisodeMemo& memo) const = 0;
  virtual bool success(const mjModel* m, const mjData* d, const Robot& robot) const = 0;
  // The scripted expert: one action (action_dim values in [-1, 1]) from privileged state.
  virtual void expert(const mjModel* m, const mjData* d, const Robot& robot, EpisodeMemo& memo,
                      float* action) const = 0;

 protected:
  TaskInfo info_;
};

std::unique_ptr<Task> make_task(const std::string& name);
std::vector<std::string> task_names();
// The Meta-World-like tasks (Control::MetaWorld; DrQ-v2's suite), without the cube suite.
std::vector<std::string> meta_world_task_names();

// Loads the task's MJCF from the asset directory (HANDS_ASSETS overrides the built-in path).
mjModel* load_model(const TaskInfo& info);
// load_model(task.info()) followed by task.prepare_model().
mjModel* load_model(const Task& task);
std::string asset_dir();

// The fixed evaluation layouts: layout i is drawn with seed first + i (i = 0..count-1).
std::vector<Layout> fixed_layouts(const Task& task, Split split, int count = 20,
                                  const std::string& shift = "", uint64_t first = 0);
// An evaluation's fresh layouts (Task::fresh_eval): layout i of evaluation `eval` is drawn from
// its own stream keyed by (seed, eval, i), the same for every distribution (so the distributions
// of one evaluation share their cube and EE starts), with slot eval * count + i.
std::vector<Layout> fresh_eval_layouts(const Task& task, Split split, int count, const std::string& shift,
                                       uint64_t seed, int64_t eval);
// The layouts evaluation `eval` of a run with `seed` uses: fresh ones if the task draws them, else
// fixed_layouts().
std::vector<Layout> eval_layouts(const Task& task, Split split, int count, const std::string& shift, uint64_t seed,
                                 int64_t eval, uint64_t first_fixed = 0);

}  // namespace hands::envs
