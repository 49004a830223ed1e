#include "learn/kernels/profile.hpp"

#include <array>
#include <atomic>
#include <mutex>

#include "core/error.hpp"

namespace hands::kernels::profile {
namespace {

constexpr int kMaxSections = 128;

struct Registry {
  std::atomic<bool> on{false};
  std::mutex mu;  // guards names / cpu / count
  std::array<std::string, kMaxSections> names;
  std::array<bool, kMaxSections> cpu{};
  std::atomic<int> count{0};
  std::array<std::atomic<int64_t>, kMaxSections> ns{};
  std::array<std::atomic<int64_t>, kMaxSections> calls{};
};

Registry& reg() {
  static Registry r;
  return r;
}

}  // namespace

bool enabled() { return reg().on.load(std::memory_order_relaxed); }
void set_enabled(bool on) { reg().on.store(on, std::memory_order_relaxed); }

int section(const std::string& name, bool cpu) {
  Registry& r = reg();
  std::lock_guard<std::mutex> lock(r.mu);
  const int n = r.count.load(std::memory_order_relaxed);
  for (int i = 0; i < n; ++i) {
    if (r.names[i] == name) return i;
  }
  if (n == kMaxSections) throw Error("profile: more than 128 sections (" + name + ")");
  r.names[n] = name;
  r.cpu[n] = cpu;
  r.count.store(n + 1, std::memory_order_release);
  return n;
}

void add(int id, int64_t ns) {
  Registry& r = reg();
  r.ns[id].fetch_add(ns, std::memory_order_relaxed);
  r.calls[id].fetch_add(1, std::memory_order_relaxed);
}

void reset() {
  Registry& r = reg();
  for (int i = 0; i < kMaxSections; ++i) {
    r.ns[i].store(0, std::memory_order_relaxed);
    r.calls[i].store(0, std::memory_order_relaxed);
  }
}

std::vector<Entry> snapshot() {
  Registry& r = reg();
  std::lock_guard<std::mutex> lock(r.mu);
  std::vector<Entry> out;
  const int n = r.count.load(std::memory_order_relaxed);
  for (int i = 0; i < n; ++i) {
    const int64_t c = r.calls[i].load(std::memory_order_relaxed);
    if (c > 0) out.push_back({r.names[i], r.cpu[i], static_cast<double>(r.ns[i].load(std::memory_order_relaxed)) * 1e-9, c});
  }
  return out;
}

std::string layer_name(const char* prefix, int layer, const char* suffix) {
  return layer < 0 ? std::string(prefix) + suffix : std::string(prefix) + std::to_string(layer) + suffix;
}

}  // namespace hands::kernels::profile
