// Opt-in timing of the learner's stages, for bench_update's per-layer breakdown. Off by
// default: a Scope then costs one relaxed atomic load and no clock read, so the layers and
// drivers keep their scopes in production code.
//
// Two kinds of section, kept apart in the report:
//   wall  a Scope on the calling thread around a whole driver call (the driver's parallel_for
//         inside): wall-clock time, the sections of one update sum to about its wall time;
//   cpu   a Scope inside oneTBB tasks (e.g. bf16 conversion and packing in the drivers):
//         summed over the threads, a share of (wall time x threads), not of wall time.
// Sections are registered by name; the same name from several call sites (both cameras'
// conv2) adds up.
#pragma once
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

namespace hands::kernels::profile {

bool enabled();
void set_enabled(bool on);
// The section named `name` (registered on first use; at most 128 names per process).
int section(const std::string& name, bool cpu = false);
void add(int id, int64_t ns);
std::string layer_name(const char* prefix, int layer, const char* suffix);
// Clears every section's time and call count (names stay registered).
void reset();

struct Entry {
  std::string name;
  bool cpu;
  double seconds;
  int64_t calls;
};
// Sections with at least one call since the last reset, in registration order.
std::vector<Entry> snapshot();

// Times its lifetime into section `name` when profiling is on. `name` is only read (and the
// section looked up) when on.
class Scope {
 public:
  explicit Scope(const char* name, bool cpu = false) {
    if (enabled()) start(section(name, cpu));
  }
  // The section prefix + layer + suffix, e.g. ("conv", 2, " wgrad"): "conv2 wgrad"; layer < 0:
  // prefix + suffix.
  Scope(const char* prefix, int layer, const char* suffix) {
    if (enabled()) start(section(layer_name(prefix, layer, suffix)));
  }
  ~Scope() {
    if (id_ >= 0) {
      add(id_, std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0_).count());
    }
  }
  Scope(const Scope&) = delete;
  Scope& operator=(const Scope&) = delete;

 private:
  using Clock = std::chrono::steady_clock;
  void start(int id) {
    id_ = id;
    t0_ = Clock::now();
  }
  int id_ = -1;
  Clock::time_point t0_{};
};

}  // namespace hands::kernels::profile
