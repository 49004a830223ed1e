#include "core/threads.hpp"

#include <tbb/global_control.h>
#include <tbb/info.h>

namespace hands {

// The control object must be built in place: a copied or moved-from global_control would end
// the limit when the temporary dies.
struct ThreadLimit::Impl {
  explicit Impl(int threads)
      : control(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(threads)) {}
  tbb::global_control control;
};

ThreadLimit::ThreadLimit(int threads)
    : threads_(threads > 0 ? threads : hardware_threads()) {
  impl_ = std::make_unique<Impl>(threads_);
}

ThreadLimit::~ThreadLimit() = default;

int hardware_threads() { return tbb::info::default_concurrency(); }

}  // namespace hands
