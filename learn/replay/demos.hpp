// learn::Demos — recorded expert demonstrations for adversarial imitation (learner=dac), as
// `hands demos` writes them: one episode per env of the scripted expert, executed with Gaussian
// action noise while the clean action is stored (the authors' panda_expert_ail.py, CUBE.md
// sections 6 and 8), with every camera's frame at every step.
//
// Frames are stored once per step (3, H, W) per camera, as the replay stores them; a frame stack
// of `frame_stack` is rebuilt by index (the episode's first frame repeated before its start),
// exactly as learn::Replay does for the policy's transitions, so both sides of the
// discriminator see the same kind of observation.
//
// File (little-endian, written atomically: temporary, fsync, rename):
//   "HANDSDMO" | u32 version | u64 payload bytes | payload | u32 CRC-32 of the payload
// payload (ByteWriter): task, shift, camera names, H, W, frame stack, action dim, action repeat,
//   noise, seed, episodes, steps, then per episode its transition count, terminal and success
//   flags, then every frame (uint8) and every action (float).
// load_demos refuses, each with one error naming the file: a missing file, a bad magic, another
// version, a truncated file, a checksum mismatch, and a payload whose sizes disagree.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/rng.hpp"

namespace hands::learn {

inline constexpr uint32_t kDemosVersion = 1;

struct Demos {
  std::string task, shift;            // the task and the distribution the demos were recorded on
  std::vector<std::string> cameras;   // camera names, in the frames' camera order
  int height = 84, width = 84, frame_stack = 3, action_dim = 4, action_repeat = 1;
  double noise = 0.1;                 // std of the executed action's Gaussian noise
  uint64_t seed = 0;                  // layout seed of the recording
  std::vector<int32_t> lengths;       // (E) transitions (actions) per episode
  std::vector<uint8_t> terminal;      // (E) ended by the task's termination (success), not a timeout
  std::vector<uint8_t> success;       // (E) held the cube at some step
  std::vector<uint8_t> frames;        // per episode (lengths + 1) steps, each (C, 3, H, W)
  std::vector<float> actions;         // per episode lengths steps, each (A): the clean actions

  int episodes() const { return static_cast<int>(lengths.size()); }
  int num_cameras() const { return static_cast<int>(cameras.size()); }
  size_t frame_bytes() const { return size_t{3} * size_t(height) * size_t(width); }
  int64_t transitions() const;        // sum of lengths
  int64_t terminal_episodes() const;  // episodes with terminal = 1
  // Appends one episode: steps + 1 observations (C, 3, H, W) each and steps actions.
  void add_episode(const uint8_t* obs, const float* acts, int steps, bool terminal_, bool success_);
  // Builds the per-episode offsets (after loading or adding).
  void index();

  // Frame of camera `cam` at step t (0..lengths[ep]) of episode ep.
  const uint8_t* frame(int ep, int t, int cam) const;
  // Stack position k (0 = oldest) of step t: step t - (frame_stack - 1 - k), clamped at 0.
  const uint8_t* stack_frame(int ep, int t, int cam, int k) const;
  const float* action(int ep, int t) const;  // (A), t < lengths[ep]
  // The camera's index in `cameras`, or -1.
  int camera_index(const std::string& name) const;

  std::vector<int64_t> step_offset, action_offset;  // (E) first step / action of each episode
};

void save_demos(const std::string& path, const Demos& demos);
Demos load_demos(const std::string& path);

// What a trainer needs of a demo file; throws ArgError("demos", ...) naming the first mismatch
// (task, a camera missing, image size, frame stack, action dim, action repeat, no transitions).
void check_demos(const Demos& d, const std::string& path, const std::string& task,
                 const std::vector<std::string>& cameras, int height, int width, int frame_stack,
                 int action_dim, int action_repeat);

// Random demonstrations for tests and benchmarks (frames uniform, actions in [-1, 1)): `episodes`
// episodes of lengths 1 + (i * 7) % max_len, every other one terminal.
Demos random_demos(Rng& rng, const std::vector<std::string>& cameras, int episodes, int max_len,
                   int height, int width, int action_dim);

}  // namespace hands::learn
