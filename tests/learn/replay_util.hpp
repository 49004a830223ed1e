// A small replay filled with random data for the agent tests (several test files use it).
#pragma once
#include <filesystem>
#include <memory>

#include "core/rng.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/replay/replay.hpp"

namespace hands::test {

// Two envs with random frames, proprio, actions and rewards; env 0 restarts at step 17.
inline std::unique_ptr<learn::Replay> random_replay(const learn::AgentConfig& a, const char* name) {
  learn::ReplayConfig c;
  c.capacity = 200;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.spec.cameras.size());
  c.height = a.height;
  c.width = a.width;
  auto r = std::make_unique<learn::Replay>(c, (std::filesystem::temp_directory_path() / name).string());
  Rng rng(5, 5);
  learn::fill_random(*r, rng, 30, {17});
  return r;
}

}  // namespace hands::test
