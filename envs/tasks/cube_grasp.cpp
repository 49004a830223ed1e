// cube-grasp: the paper's cube-grasping suite (Section 3, Appendix A), every fact from the
// authors' PyBullet code as ../shared/docs/CUBE.md records it (sections cited below).
//
// Layout: pos[0] the cube, pos[1..3] the distractors, pos[4] the grasp point's start; z_shift,
// texture and distractor_colour carry the env's shift. A distribution is one of kShifts (the
// train distributions of the three variants and their test distributions).
//
// Control (section 1): the mocap target of the grasp point moves by kMoveScale a[0:3] per env step
// (0.1 s = frame_skip 20 x 5 ms), the gripper width by 0.05 a[3]. The authors' nominal step is
// 0.1 a, but their code moves 0.049 per unit action (stale link state halves it) and drifts by
// about (0, -1.2, +1.4) cm per idle step (null-space IK error re-based every substep). We
// reproduce both (the drift scaled by BatchConfig::drift): the target also moves by
// kDriftRate * (kDriftTo - grasp point) per env step, whatever the action.
//
// State the reward and the success test need lives in mjData (saved with it): userdata[0] is the
// last gripper command a[3] (holding needs it < 0), [1] the table texture, [2..4] the distractor
// colours (-1 = parked); the table's height is the table mocap's.
#include <cmath>
#include <cstring>

#include "envs/reward.hpp"
#include "envs/tasks/common.hpp"
#include "envs/tasks/cube_textures.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

constexpr double kMoveScale = 0.049;   // m per unit action per env step (CUBE.md section 11)
constexpr double kGripScale = 0.05;    // m of total finger width per unit action per env step
constexpr double kMaxWidth = 0.08;     // both fingers at 0.04
constexpr double kHoldWidth = 0.015;   // holding needs a wider grip than this
constexpr double kLift = 0.25;         // success: the cube's centre 0.25 m above its start
constexpr double kCubeHalf = 0.025;
constexpr double kTableTop = 0.025;    // table surface at z_shift 0
constexpr double kTableBaseZ = -0.6;   // the table body's z at z_shift 0 (table.urdf)
// The authors' idle drift, modelled as a pull of the target towards a point (per axis, per env
// step): their IK's null space pulls the arm towards its rest pose, whose grasp point is at
// (0, -0.175, 0.675), and the pull weakens as the arm comes closer. Calibrated on CUBE.md
// section 11: at the start boxes' centre (0, -0.1, 0.2) it moves (0, -0.012, +0.014) per step, and
// 40 idle steps from there end at (0.003, -0.248, 0.473). Unmeasured elsewhere (near the table
// the model gives ~(0, +0.004, +0.020) per step; theirs is not known there).
constexpr Vec3 kDriftRate{0.0, 0.078, 0.042};
constexpr Vec3 kDriftTo{0.0, -0.254, 0.533};
// The mocap target never leads the grasp point by more than this per axis: a blocked hand (the
// fingers on the table) is pushed by a bounded weld force, as the authors' IK target is re-based
// on the current pose every substep.
constexpr double kMaxLead = 0.06;
// Where the grasp point's target may go (the authors have no bounds; ours keep the weld inside
// the arm's reach, 0.35 m around every start and cube).
constexpr Vec3 kTargetLo{-0.45, -0.75, -0.10}, kTargetHi{0.45, 0.15, 0.60};
constexpr Vec3 kBase{0.0, 0.3, 0.0};  // the robot's base frame (the authors subtract link0's COM)

const Box3 kEeBox{{-0.1, -0.2, 0.15}, {0.1, 0.0, 0.25}};          // section 1, not shifted
const Box3 kCubeBox{{-0.1, -0.4, 0.05}, {0.1, -0.2, 0.05}};        // section 2, z = 0.05 + z_shift
const Box3 kDistractorBox{{-0.25, -0.55, 0.05}, {0.25, -0.05, 0.05}};

struct Colour {
  const char* name;
  float rgba[4];
};
// Section 2: red, green, blue, brown (the target's tint without its texture), white, black.
constexpr Colour kColours[] = {{"red", {1, 0, 0, 1}},
                               {"green", {0, 1, 0, 1}},
                               {"blue", {0, 0, 1, 1}},
                               {"brown", {170 / 255.f, 100 / 255.f, 30 / 255.f, 1}},
                               {"white", {1, 1, 1, 1}},
                               {"black", {0, 0, 0, 1}}};
constexpr int kNumColours = 6;

enum class Family { Height, Distractors, Textures };
enum Textures { kWood = 0, kTrainTextures = 1, kTestTextures = 2 };

// One distribution: its table height, distractor set (-2 none, -1 one red + one green + one
// blue, c >= 0 three of colour c) and table textures.
struct Shift {
  const char* name;
  Family family;
  bool train;  // the train distribution of its family
  double z_shift;
  int distractors;
  int textures;
};
constexpr Shift kShifts[] = {
    {"train", Family::Height, true, 0.0, -2, kWood},
    {"height-0.10", Family::Height, false, -0.10, -2, kWood},
    {"height-0.05", Family::Height, false, -0.05, -2, kWood},
    {"height+0.05", Family::Height, false, +0.05, -2, kWood},
    {"height+0.10", Family::Height, false, +0.10, -2, kWood},
    {"distractors-mix", Family::Distractors, true, 0.0, -1, kWood},
    {"distractors-red", Family::Distractors, false, 0.0, 0, kWood},
    {"distractors-green", Family::Distractors, false, 0.0, 1, kWood},
    {"distractors-blue", Family::Distractors, false, 0.0, 2, kWood},
    {"distractors-brown", Family::Distractors, false, 0.0, 3, kWood},
    {"distractors-white", Family::Distractors, false, 0.0, 4, kWood},
    {"distractors-black", Family::Distractors, false, 0.0, 5, kWood},
    {"textures-train", Family::Textures, true, 0.0, -2, kTrainTextures},
    {"textures-test", Family::Textures, false, 0.0, -2, kTestTextures},
};
struct FamilyName {
  const char* name;
  Family family;
};
constexpr FamilyName kFamilies[] = {
    {"height", Family::Height}, {"distractors", Family::Distractors}, {"textures", Family::Textures}};

std::string all_shift_names() {
  std::string s;
  for (const FamilyName& f : kFamilies) s += std::string(s.empty() ? "" : ", ") + f.name;
  for (const Shift& sh : kShifts) s += std::string(", ") + sh.name;
  return s;
}

const Shift* find_shift(const std::string& name) {
  for (const Shift& s : kShifts) {
    if (name == s.name) return &s;
  }
  return nullptr;
}

// "" is the height family (the base task); a family name stands for its train distribution.
bool find_family(const std::string& name, Family* out) {
  if (name.empty()) {
    *out = Family::Height;
    return true;
  }
  for (const FamilyName& f : kFamilies) {
    if (name == f.name) {
      *out = f.family;
      return true;
    }
  }
  return false;
}

const Shift& train_of(Family f) {
  for (const Shift& s : kShifts) {
    if (s.family == f && s.train) return s;
  }
  throw Error("cube-grasp: no train distribution");
}

bool boxes_overlap(const Vec3& a, const Vec3& b) {
  // Two yaw-0 cubes of 5 cm touch when both centre offsets are below one edge (plus 2 mm, as the
  // authors' contact test after collision detection counts touching within the margin).
  return std::abs(a[0] - b[0]) < 2 * kCubeHalf + 0.002 && std::abs(a[1] - b[1]) < 2 * kCubeHalf + 0.002;
}

class CubeGrasp final : public Task {
 public:
  CubeGrasp() : Task(make_info()) {}

  static TaskInfo make_info() {
    TaskInfo t;
    t.name = "cube-grasp";
    t.asset = "cube_grasp.xml";
    t.observability = Observability::High;
    t.hand_init = {0.0, -0.1, 0.2};  // the authors' fixed EE init: the arm's home posture
    t.hand_init_yaw = -M_PI / 2;     // fingers open along world x, the arm reaching towards -y
    t.hand_low = kTargetLo;
    t.hand_high = kTargetHi;
    t.action_dim = 4;
    t.proprio_dim = 6;               // EE - base (3), width in [-1, 1] (1), finger contacts (2)
    t.episode_steps = 20;            // 40 env steps at action repeat 2 (gym's TimeLimit)
    t.control = Control::EndEffector;
    t.frame_skip = 20;               // 20 x 5 ms = 0.1 s per env step: 10 Hz
    t.reset_hold_steps = 4;          // 0.4 s: the arm reaches the sampled start, the cube settles
    t.open_grip_ctrl = 0.04;
    t.repeat_discount = 0.99;        // the authors' DrQ ActionRepeatWrapper: r1 + 0.99 r2
    t.terminate_on_success = true;
    t.objects = {{"cube", kCubeBox, kCubeBox}, {"ee start", kEeBox, kEeBox},
                 {"distractors", kDistractorBox, kDistractorBox}};
    t.notes = "same boxes for every distribution; shift=" + all_shift_names();
    return t;
  }

  void bind(const mjModel* m) override {
    table_mocap_ = require_mocap(m, "table");
    table_geom_ = require(m, mjOBJ_GEOM, "table_top");
    cube_joint_ = require(m, mjOBJ_JOINT, "cube");
    cube_body_ = require(m, mjOBJ_BODY, "cube");
    cube_geom_ = require(m, mjOBJ_GEOM, "cube");
    const char* names[3] = {"distractor0", "distractor1", "distractor2"};
    for (int k = 0; k < 3; ++k) {
      distractor_joint_[k] = require(m, mjOBJ_JOINT, names[k]);
      distractor_geom_[k] = require(m, mjOBJ_GEOM, names[k]);
    }
    finger_body_[0] = require(m, mjOBJ_BODY, "rightclaw");
    finger_body_[1] = require(m, mjOBJ_BODY, "leftclaw");
    finger_qpos_[0] = m->jnt_qposadr[require(m, mjOBJ_JOINT, "r_close")];
    finger_qpos_[1] = m->jnt_qposadr[require(m, mjOBJ_JOINT, "l_close")];
    if (m->nuserdata < 5) throw Error("cube-grasp model needs nuserdata >= 5");
    for (int k = 0; k <= kNumTableTextures; ++k) {
      const std::string name = "table_tex" + std::to_string(k);
      table_tex_[k] = mj_name2id(m, mjOBJ_TEXTURE, name.c_str());
      if (table_tex_[k] < 0) throw Error("cube-grasp model has no texture '" + name + "'");
    }
  }

  void prepare_model(mjModel* m) const override { write_table_textures(m); }

  std::vector<std::string> shifts() const override {
    std::vector<std::string> out;
    for (const FamilyName& f : kFamilies) out.push_back(f.name);
    for (const Shift& s : kShifts) out.push_back(s.name);
    return out;
  }

  Layout sample_layout(Rng& rng, Split split) const override {
    return sample_layout(rng, split, "");
  }

  Layout sample_layout(Rng& rng, Split split, const std::string& name) const override {
    return draw(rng, resolve(split, name));
  }

  std::vector<Distribution> eval_distributions(const std::string& name) const override {
    Family family;
    if (!find_family(name, &family)) {
      const Shift* s = find_shift(name);
      if (!s) throw ArgError("shift", "unknown shift '" + name + "' (known: " + all_shift_names() + ")");
      family = s->family;
    }
    std::vector<Distribution> out = {{train_of(family).name, Split::Train, train_of(family).name, false}};
    for (const Shift& s : kShifts) {
      if (s.family == family && !s.train) out.push_back({s.name, Split::Test, s.name, true});
    }
    // The authors' DrQ evaluates the mixed set as a 7th distractor test (CUBE.md section 2); it is
    // the training set, so it is evaluated and logged but not out of distribution (their DAgger
    // never evaluates it, and Table 1 is out-of-distribution success).
    if (family == Family::Distractors) out.push_back({"distractors-mix", Split::Test, "distractors-mix", false});
    return out;
  }

  // CUBE.md section 6: the authors draw new random episodes at every evaluation; the table
  // textures cycle through the distribution's list by slot, so every held-out texture is seen.
  bool fresh_eval() const override { return true; }

  Layout sample_eval_layout(Rng& rng, Split split, const std::string& name, int64_t slot) const override {
    Layout l = draw(rng, resolve(split, name));
    if (l.texture >= 1 + kNumTrainTextures) {
      l.texture = 1 + kNumTrainTextures + static_cast<int>(slot % (kNumTableTextures - kNumTrainTextures));
    } else if (l.texture >= 1) {
      l.texture = 1 + static_cast<int>(slot % kNumTrainTextures);
    }
    return l;
  }

  bool in_narrow(const Layout&) const override { return true; }

  Vec3 hand_start(const Layout& layout) const override { return layout.pos[4]; }

  void place(const mjModel* m, mjData* d, const Layout& layout) const override {
    set_mocap_pos(d, table_mocap_, {0.0, -0.3, kTableBaseZ + layout.z_shift});
    set_free_pose(m, d, cube_joint_, layout.pos[0]);
    for (int k = 0; k < 3; ++k) {
      const bool used = layout.distractor_colour[k] >= 0;
      // Unused distractors rest on the floor behind the third-person camera, not drawn.
      set_free_pose(m, d, distractor_joint_[k], used ? layout.pos[1 + k] : Vec3{1.0 + 0.2 * k, -3.0, -0.695});
      d->userdata[2 + k] = layout.distractor_colour[k];
    }
    d->userdata[0] = 1;  // gripper opening: not holding
    d->userdata[1] = layout.texture;
  }

  void begin_episode(const mjModel*, const mjData*, const Robot&, EpisodeMemo& memo) const override {
    memo.v[0] = 0;  // z_scaled_old: 0 at reset, updated only while holding
    memo.phase = 0;
  }

  // The grasp point's target moves by kMoveScale a / substeps before every physics step (a
  // smooth 0.49 m/s at |a| = 1, as the authors' IK target advances by delta/24 per substep; a
  // jump of the whole step at once would shake the cube out of the fingers). The finger target is
  // set once per env step from the current width, as the authors' grip = width + delta.
  void apply_action(const mjModel*, mjData* d, const Robot& robot, const float* a, int substep,
                    int substeps, double drift) const override {
    const Vec3 ee = robot.hand(d);
    mjtNum* mocap = d->mocap_pos + 3 * robot.mocap;
    for (int k = 0; k < 3; ++k) {
      const double pull = drift * kDriftRate[k] * (kDriftTo[k] - ee[k]);
      double t = mocap[k] + (kMoveScale * a[k] + pull) / substeps;
      t = std::clamp(t, ee[k] - kMaxLead, ee[k] + kMaxLead);
      mocap[k] = std::clamp(t, kTargetLo[k], kTargetHi[k]);
    }
    if (substep != 0) return;
    const double target = std::clamp(width(d) + kGripScale * a[3], 0.0, kMaxWidth);
    d->ctrl[robot.finger_ctrl[0]] = 0.5 * target;
    d->ctrl[robot.finger_ctrl[1]] = 0.5 * target;
    d->userdata[0] = a[3];
  }

  // CUBE.md section 5: -|ee - cube| + 10 holding - 0.5, + 100 (z_scaled - z_scaled_old) while
  // holding (z_scaled_old follows only then), + 1000 at success.
  float step_reward(const mjModel* m, const mjData* d, const Robot& robot,
                    EpisodeMemo& memo) const override {
    const bool hold = holding(m, d);
    double r = -distance(robot.hand(d), cube(d)) + (hold ? 10.0 : 0.0) - 0.5;
    if (hold) {
      const double z = z_scaled(d);
      r += 100.0 * (z - memo.v[0]);
      memo.v[0] = z;
    }
    if (hold && z_scaled(d) >= 1.0) r += 1000.0;
    return static_cast<float>(r);
  }

  float reward(const mjModel* m, const mjData* d, const Robot& robot,
               const EpisodeMemo& memo) const override {
    EpisodeMemo copy = memo;
    return step_reward(m, d, robot, copy);
  }

  bool success(const mjModel* m, const mjData* d, const Robot&) const override {
    return holding(m, d) && z_scaled(d) >= 1.0;
  }

  void proprio(const mjModel* m, const mjData* d, const Robot& robot, float* p) const override {
    const Vec3 ee = robot.hand(d);
    for (int k = 0; k < 3; ++k) p[k] = static_cast<float>(ee[k] - kBase[k]);
    p[3] = static_cast<float>((width(d) - 0.04) / 0.04);
    // Contact with any body but the other finger: the authors' PyBullet robot does not collide
    // with itself, so fingers closed on nothing read -1 there.
    for (int f = 0; f < 2; ++f) {
      p[4 + f] = touches(m, d, finger_body_[f], -1, finger_body_[1 - f]) ? 1.f : -1.f;
    }
  }

  // CUBE.md section 6, on privileged state.
  void expert(const mjModel* m, const mjData* d, const Robot& robot, EpisodeMemo&,
              float* action) const override {
    const Vec3 ee = robot.hand(d), c = cube(d);
    if (holding(m, d)) {
      action[0] = action[1] = 0;
      action[2] = 1;
      action[3] = -0.25f;
      return;
    }
    if (std::hypot(ee[0] - c[0], ee[1] - c[1]) < 0.015 && ee[2] < c[2] + 0.01) {
      action[0] = action[1] = action[2] = 0;
      action[3] = -1;
      return;
    }
    // Full speed (a unit vector) towards the cube's centre less 1 cm, as the authors' expert:
    // against the drift only full speed gets down to the cube (a slower approach stalls where its
    // pull equals the drift's, ~2 cm above the table).
    const Vec3 to = {c[0] - ee[0], c[1] - ee[1], c[2] - 0.01 - ee[2]};
    const double n = std::sqrt(to[0] * to[0] + to[1] * to[1] + to[2] * to[2]);
    for (int k = 0; k < 3; ++k) action[k] = n > 0 ? static_cast<float>(to[k] / n) : 0.f;
    action[3] = width(d) < 0.075 ? 1.f : 0.f;
  }

  void decorate_scene(const mjModel*, const mjData* d, mjvScene* scn) const override {
    int kept = 0;
    for (int g = 0; g < scn->ngeom; ++g) {
      mjvGeom& geom = scn->geoms[g];
      bool keep = true;
      if (geom.objtype == mjOBJ_GEOM) {
        if (geom.objid == table_geom_) {
          const int t = static_cast<int>(d->userdata[1]);
          geom.texid = table_tex_[std::clamp(t, 0, kNumTableTextures)];
        }
        for (int k = 0; k < 3; ++k) {
          if (geom.objid != distractor_geom_[k]) continue;
          const int c = static_cast<int>(d->userdata[2 + k]);
          if (c < 0 || c >= kNumColours) {
            keep = false;
          } else {
            std::memcpy(geom.rgba, kColours[c].rgba, sizeof(geom.rgba));
          }
        }
      }
      if (keep) scn->geoms[kept++] = geom;
    }
    scn->ngeom = kept;
  }

  // Public for the tests through the task interface's privileged state.
  bool holding(const mjModel* m, const mjData* d) const {
    return d->userdata[0] < 0 && width(d) > kHoldWidth && touches(m, d, finger_body_[0], cube_geom_) &&
           touches(m, d, finger_body_[1], cube_geom_);
  }

 private:
  const Shift& resolve(Split split, const std::string& name) const {
    if (const Shift* s = find_shift(name)) return *s;
    Family family;
    if (!find_family(name, &family)) {
      throw ArgError("shift", "unknown shift '" + name + "' (known: " + all_shift_names() + ")");
    }
    if (split == Split::Test) {
      std::string tests;
      for (const Distribution& dist : eval_distributions(name)) {
        if (dist.split == Split::Test) tests += (tests.empty() ? "" : ", ") + dist.name;
      }
      throw ArgError("shift", "cube-grasp's test layouts are one named distribution: give shift= one of " + tests);
    }
    return train_of(family);
  }

  Layout draw(Rng& rng, const Shift& s) const {
    Layout l;
    l.z_shift = s.z_shift;
    l.pos[4] = kEeBox.sample(rng);
    l.pos[0] = kCubeBox.sample(rng);
    l.pos[0][2] += s.z_shift;
    if (s.textures == kTrainTextures) l.texture = 1 + static_cast<int>(rng.below(kNumTrainTextures));
    if (s.textures == kTestTextures) {
      l.texture = 1 + kNumTrainTextures + static_cast<int>(rng.below(kNumTableTextures - kNumTrainTextures));
    }
    if (s.distractors == -2) return l;
    for (int k = 0; k < 3; ++k) l.distractor_colour[k] = s.distractors == -1 ? k : s.distractors;
    // Re-sample all three until no two of {distractors, target} touch (section 2).
    for (int attempt = 0; attempt < 100000; ++attempt) {
      bool clear = true;
      for (int k = 0; k < 3; ++k) {
        l.pos[1 + k] = kDistractorBox.sample(rng);
        l.pos[1 + k][2] += s.z_shift;
      }
      for (int a = 0; a < 4 && clear; ++a) {
        for (int b = a + 1; b < 4 && clear; ++b) clear = !boxes_overlap(l.pos[a], l.pos[b]);
      }
      if (clear) return l;
    }
    throw Error("cube-grasp: could not place the distractors");
  }

  double width(const mjData* d) const { return d->qpos[finger_qpos_[0]] + d->qpos[finger_qpos_[1]]; }
  Vec3 cube(const mjData* d) const { return body_pos(d, cube_body_); }
  double z_shift(const mjData* d) const { return d->mocap_pos[3 * table_mocap_ + 2] - kTableBaseZ; }
  double z_scaled(const mjData* d) const {
    return (cube(d)[2] - (2 * kCubeHalf + z_shift(d))) / kLift;
  }
  // Whether any geom of `body` is in contact with geom `other` (-1: with anything but a geom of
  // body `ignore`).
  static bool touches(const mjModel* m, const mjData* d, int body, int other, int ignore = -1) {
    for (int c = 0; c < d->ncon; ++c) {
      const mjContact& con = d->contact[c];
      const int b1 = m->geom_bodyid[con.geom1], b2 = m->geom_bodyid[con.geom2];
      if (b1 == body && b2 != ignore && (other < 0 || con.geom2 == other)) return true;
      if (b2 == body && b1 != ignore && (other < 0 || con.geom1 == other)) return true;
    }
    return false;
  }

  int table_mocap_ = -1, table_geom_ = -1, cube_joint_ = -1, cube_body_ = -1, cube_geom_ = -1;
  int distractor_joint_[3] = {-1, -1, -1}, distractor_geom_[3] = {-1, -1, -1};
  int finger_body_[2] = {-1, -1}, finger_qpos_[2] = {0, 0};
  int table_tex_[kNumTableTextures + 1] = {};
};

}  // namespace

std::unique_ptr<Task> make_cube_grasp() { return std::make_unique<CubeGrasp>(); }

}  // namespace hands::envs
