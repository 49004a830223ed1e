#include "core/threads.hpp"

#include <tbb/global_control.h>
#include <tbb/info.h>

namespace hands {

struct ThreadLimit::Impl {
  tbb::global_control control;
};

ThreadLimit::ThreadLimit(int threads)
    : threads_(threads > 0 ? threads : hardware_threads()) {
  impl_ = std::make_unique<Impl>(
      Impl{tbb::global_control(tbb::global_control::max_allowed_parallelism,
                               static_cast<size_t>(threads_))});
}

ThreadLimit::~ThreadLimit() = default;

int hardware_threads() { return tbb::info::default_concurrency(); }

}  // namespace hands
