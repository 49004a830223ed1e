// peg-insert-side-hard: peg-insert-side with the box far to the left and the peg far in front of
// or behind the hand (a coin flip per episode), so at reset neither shows in the hand camera.
// Layout: pos[0] = peg, train x in [-0.025, 0.025], test x in [-0.3, 0.1] outside that, at y 0.85
// (left) or 0.35 (right), z 0.02; pos[1] = box, x -0.525, train y in [0.5, 0.6], test y in
// [0.3, 0.75] outside that. Hand box (-0.5, 0.25, 0.045)-(0.5, 1, 0.5).
#include "core/error.hpp"
#include "envs/tasks/peg.hpp"
#include "envs/tasks/tasks.hpp"

namespace hands::envs {

namespace {

// Per side (0 = left, 1 = right): the peg's train and test boxes.
const Box3 kPegNarrow[2] = {{{-0.025, 0.85, 0.02}, {0.025, 0.85, 0.02}},
                            {{-0.025, 0.35, 0.02}, {0.025, 0.35, 0.02}}};
const Box3 kPegWide[2] = {{{-0.3, 0.85, 0.02}, {0.1, 0.85, 0.02}},
                          {{-0.3, 0.35, 0.02}, {0.1, 0.35, 0.02}}};
const Box3 kBoxNarrow = {{-0.525, 0.5, -0.001}, {-0.525, 0.6, 0.001}};
const Box3 kBoxWide = {{-0.525, 0.3, -0.001}, {-0.525, 0.75, 0.001}};

class PegInsertSideHard final : public PegTask {
 public:
  PegInsertSideHard() : PegTask(make_info(), 0.0, /*near_peg_term=*/true) {}

  static TaskInfo make_info() {
    TaskInfo t;
    t.name = "peg-insert-side-hard";
    t.asset = "peg_insert_side_hard.xml";
    t.observability = Observability::Low;
    t.hand_init = {0.0, 0.55, 0.05};
    t.hand_low = {-0.5, 0.25, 0.045};
    t.hand_high = {0.5, 1.0, 0.5};
    // The peg's entry spans both sides (the split tests check x and y against it); the per-side
    // boxes are kPegNarrow / kPegWide.
    t.objects = {{"peg", {{-0.025, 0.35, 0.02}, {0.025, 0.85, 0.02}},
                  {{-0.3, 0.35, 0.02}, {0.1, 0.85, 0.02}}},
                 {"box", kBoxNarrow, kBoxWide}};
    t.notes = "coin flip: peg left (y 0.85) or right (y 0.35)";
    return t;
  }

  Layout sample_layout(Rng& rng, Split split) const override {
    Layout layout;
    layout.flip = rng.uniform() < 0.5f ? 0 : 1;
    if (split == Split::Train) {
      layout.pos[0] = kPegNarrow[layout.flip].sample(rng);
      layout.pos[1] = kBoxNarrow.sample(rng);
      return layout;
    }
    // Test: resample until neither the peg nor the box lies in its train box.
    for (int attempt = 0; attempt < 100000; ++attempt) {
      layout.pos[0] = kPegWide[layout.flip].sample(rng);
      layout.pos[1] = kBoxWide.sample(rng);
      if (!kPegNarrow[layout.flip].contains_xy(layout.pos[0]) && !kBoxNarrow.contains_xy(layout.pos[1])) {
        return layout;
      }
    }
    throw Error("peg-insert-side-hard: could not draw a test layout");
  }

  bool in_narrow(const Layout& layout) const override {
    return kPegNarrow[layout.flip].contains_xy(layout.pos[0]) && kBoxNarrow.contains_xy(layout.pos[1]);
  }
};

}  // namespace

std::unique_ptr<Task> make_peg_insert_side_hard() { return std::make_unique<PegInsertSideHard>(); }

}  // namespace hands::envs
