// The stacked observations the evaluation acts on (hands train's evaluate(), the Python
// module's hands.Policy): frame stacks kept by copying, since there is no replay to index into.
#pragma once
#include <cstdint>
#include <cstring>
#include <vector>

namespace hands::tools {

// n envs' stacks of f frames per camera and f proprioception vectors, with the frame pointers
// Learner::act() takes.
struct FrameStacks {
  int n = 0, c = 0, f = 0, p = 0;
  size_t frame = 0;
  std::vector<uint8_t> frames;        // (n, c, f, 3, H, W)
  std::vector<float> proprio;         // (n, f, p)
  std::vector<const uint8_t*> ptrs;   // (n, c, f)
  FrameStacks(int n_, int c_, int f_, int p_, int h, int w)
      : n(n_), c(c_), f(f_), p(p_), frame(static_cast<size_t>(3) * h * w),
        frames(static_cast<size_t>(n) * c * f * frame), proprio(static_cast<size_t>(n) * f * p),
        ptrs(static_cast<size_t>(n) * c * f) {
    for (size_t i = 0; i < ptrs.size(); ++i) ptrs[i] = frames.data() + i * frame;
  }
  // Appends env e's newest observation; at an episode start it fills the whole stack with it.
  void push(int e, const uint8_t* obs, const float* prop, bool first) {
    float* pe = &proprio[static_cast<size_t>(e) * f * p];
    if (!first) {  // drop the oldest entry: slot j takes slot j + 1
      for (int cam = 0; cam < c; ++cam) {
        for (int j = 0; j + 1 < f; ++j) std::memcpy(slot(e, cam, j), slot(e, cam, j + 1), frame);
      }
      std::memmove(pe, pe + p, sizeof(float) * p * (f - 1));
    }
    for (int k = first ? 0 : f - 1; k < f; ++k) {
      for (int cam = 0; cam < c; ++cam) std::memcpy(slot(e, cam, k), obs + cam * frame, frame);
      std::memcpy(pe + static_cast<size_t>(k) * p, prop, sizeof(float) * p);
    }
  }
  uint8_t* slot(int e, int cam, int j) {
    return frames.data() + ((static_cast<size_t>(e) * c + cam) * f + j) * frame;
  }
};

}  // namespace hands::tools
