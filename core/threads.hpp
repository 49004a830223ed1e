// Thread-count control for oneTBB. Results never depend on the count (fixed-grain partitioning
// everywhere); only speed does.
#pragma once
#include <memory>

namespace hands {

// Limits oneTBB to `threads` workers for the lifetime of the object (0 = all cores).
class ThreadLimit {
 public:
  explicit ThreadLimit(int threads);
  ~ThreadLimit();
  ThreadLimit(const ThreadLimit&) = delete;
  ThreadLimit& operator=(const ThreadLimit&) = delete;
  int threads() const { return threads_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int threads_;
};

int hardware_threads();

}  // namespace hands
