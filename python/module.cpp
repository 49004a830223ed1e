// _hands: the compiled half of `import hands` (python/hands/__init__.py is the other half).
//
// Env is one envs::Batch with its render::Atlas (or, for hands train's evaluation layouts, one
// batch per distribution drawn by one atlas, exactly as the trainer's evaluation); Policy is a
// trained run's learner acting as that evaluation does. Both
//   - expose their own buffers as NumPy views that hold a reference to the object (the Python
//     side marks them read-only and copies them by default: they change every step),
//   - check every input (shape, dtype, NaN) before any env moves and raise ValueError naming it,
//   - release the GIL while physics, rendering and the networks run, inside a oneTBB arena of
//     the object's own thread count (results never depend on it).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <dlfcn.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/timer.hpp"
#include "envs/batch.hpp"
#include "render/atlas.hpp"
#include "render/context.hpp"
#include "tools/cameras.hpp"
#include "tools/common.hpp"
#include "tools/frame_stacks.hpp"
#include "tools/train.hpp"

namespace py = pybind11;

namespace hands::python {

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using ByteArray = py::array_t<uint8_t, py::array::c_style>;

// A C-order view of `ptr` with `shape`, holding a reference to `owner` (which owns the memory).
template <typename T>
py::array view(const T* ptr, const std::vector<py::ssize_t>& shape, py::handle owner,
               const py::dtype& dt = py::dtype::of<T>()) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = static_cast<py::ssize_t>(sizeof(T));
  for (size_t k = shape.size(); k-- > 0;) {
    strides[k] = stride;
    stride *= shape[k];
  }
  return py::array(dt, shape, strides, ptr, owner);
}

std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t k = 0; k < a.ndim(); ++k) s += (k ? ", " : "") + std::to_string(a.shape(k));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

envs::Split parse_split(const std::string& s) {
  if (s == "train") return envs::Split::Train;
  if (s == "test") return envs::Split::Test;
  throw ArgError("split", "must be 'train' or 'test' (got '" + s + "')");
}

// A oneTBB arena of `threads` workers (0: all cores); ArgError when negative.
std::unique_ptr<tbb::task_arena> make_arena(int threads) {
  if (threads < 0) throw ArgError("threads", "must be >= 0 (0 = all cores), got " + std::to_string(threads));
  // (automatic is read as a value: libtbb does not define the member.)
  const int automatic = tbb::task_arena::automatic;
  return std::make_unique<tbb::task_arena>(threads > 0 ? threads : automatic);
}

// MuJoCo 2.2 finds its OpenGL functions once per process, through the first of libGLX, libGL,
// libEGL and libOSMesa that is already loaded. A module imported before hands that loads GLVND's
// libGL (Debian's torch does, through OpenCV and Qt) would make it pick GLX, which has no context
// here: mjr_makeContext then fails and exits the process. So at import: refuse, naming the cause,
// if one of those is loaded already; else make one OSMesa context now, so the loader settles on
// OSMesa before anything imported later can load libGL.
void prepare_gl() {
  for (const char* lib : {"libGLX.so", "libGL.so", "libEGL.so"}) {
    if (void* h = dlopen(lib, RTLD_LAZY | RTLD_NOLOAD)) {
      dlclose(h);
      throw py::import_error(
          std::string("hands: ") + lib + " is already loaded in this process (a module imported before "
          "hands, e.g. torch, loaded it); MuJoCo 2.2 would render through it instead of OSMesa and fail. "
          "Import hands first: `import hands` before `import torch`.");
    }
  }
  const std::unique_ptr<envs::Task> task = envs::make_task("reach-hard");
  mjModel* m = envs::load_model(*task);
  try {
    render::GlContext probe(m, 16, 16, render::Target::kWindow);
  } catch (...) {
    mj_deleteModel(m);
    throw;
  }
  mj_deleteModel(m);
}

}  // namespace

// What hands.make() passes down (python/hands/__init__.py documents each).
struct EnvOptions {
  std::string task = "button-press";
  int num_envs = 8;
  std::vector<std::string> cameras = {"h", "3"};
  int size = 84;
  std::string split = "train", shift;
  uint64_t seed = 0;
  int threads = 0, contexts = 2;
  int episode_steps = 0, action_repeat = 2;
  // "sampled": layouts from the (seed, env index) streams; "fixed": env i always resets to the
  // evaluation's fixed layout i of the split; "eval": hands train's evaluation, num_envs fixed
  // layouts of each of the task's evaluation distributions (one batch each, one atlas).
  std::string layouts = "sampled";
  // For "fixed" and "eval" on a task that draws fresh evaluation layouts (the cube suite): which
  // evaluation of a run with `seed` to reproduce (hands train's loop_.evals at that evaluation).
  int64_t eval_index = 0;
};

class Env {
 public:
  explicit Env(const EnvOptions& o) : opt_(o) {
    if (o.num_envs < 1 || o.num_envs > 4096) {
      throw ArgError("num_envs", "must be in 1..4096, got " + std::to_string(o.num_envs));
    }
    if (o.size < 16 || o.size > 1024) throw ArgError("size", "must be in 16..1024, got " + std::to_string(o.size));
    if (o.contexts < 1 || o.contexts > 16) {
      throw ArgError("contexts", "must be in 1..16, got " + std::to_string(o.contexts));
    }
    arena_ = make_arena(o.threads);
    envs::BatchConfig bc;
    bc.task = o.task;
    bc.num_envs = o.num_envs;
    bc.seed = o.seed;
    bc.split = parse_split(o.split);
    bc.shift = o.shift;
    bc.episode_steps = o.episode_steps;
    bc.action_repeat = o.action_repeat;
    const std::unique_ptr<envs::Task> task = envs::make_task(o.task);
    if (o.layouts == "sampled") {
      dist_names_ = {o.split + (o.shift.empty() ? "" : ":" + o.shift)};
      batches_.push_back(std::make_unique<envs::Batch>(bc));
    } else if (o.layouts == "fixed") {
      dist_names_ = {o.split + (o.shift.empty() ? "" : ":" + o.shift)};
      bc.fixed_layouts = envs::eval_layouts(*task, bc.split, o.num_envs, o.shift, o.seed, o.eval_index);
      batches_.push_back(std::make_unique<envs::Batch>(bc));
    } else if (o.layouts == "eval") {
      // As Trainer: one batch of fixed layouts per distribution (train first), one atlas.
      for (const envs::Distribution& d : task->eval_distributions(o.shift)) {
        bc.split = d.split;
        bc.shift = d.shift;
        bc.fixed_layouts = envs::eval_layouts(*task, d.split, o.num_envs, d.shift, o.seed, o.eval_index);
        dist_names_.push_back(d.name);
        batches_.push_back(std::make_unique<envs::Batch>(bc));
      }
    } else {
      throw ArgError("layouts", "must be 'sampled', 'fixed' or 'eval' (got '" + o.layouts + "')");
    }
    const envs::Batch& b0 = *batches_.front();
    per_ = b0.size();
    n_ = per_ * static_cast<int>(batches_.size());
    a_dim_ = b0.action_dim();
    p_dim_ = b0.proprio_dim();
    for (auto& b : batches_) datas_.insert(datas_.end(), b->data(), b->data() + per_);
    if (!o.cameras.empty()) {
      std::string list;
      for (const std::string& c : o.cameras) list += (list.empty() ? "" : ",") + c;
      const std::vector<int> cams = tools::parse_cameras(b0.model(), "cameras", list);
      render::AtlasConfig rc;
      rc.width = rc.height = o.size;
      rc.contexts = o.contexts;
      tools::decorate_for(rc, b0);
      atlas_ = std::make_unique<render::Atlas>(b0.model(), n_, cams, rc);
    }
    terminated_.assign(n_, 0);
    truncated_.assign(n_, 0);
    if (batches_.size() > 1) {
      own_proprio_.assign(static_cast<size_t>(n_) * p_dim_, 0.f);
      own_reward_.assign(n_, 0.f);
      own_success_.assign(n_, 0);
      own_ep_success_.assign(n_, 0);
      own_first_.assign(n_, 0);
      own_ep_step_.assign(n_, 0);
    }
    observe();
  }

  // Every env's next agent step; `actions` (N, A), checked before any env moves.
  void step(const FloatArray& actions) {
    std::lock_guard<std::mutex> lock(mutex_);
    check_open();
    if (actions.ndim() != 2 || actions.shape(0) != n_ || actions.shape(1) != a_dim_) {
      throw py::value_error("actions: expected shape (" + std::to_string(n_) + ", " + std::to_string(a_dim_) +
                            ") (num_envs, action_dim), got " + shape_of(actions));
    }
    const float* a = actions.data();
    for (int i = 0; i < n_; ++i) {
      for (int k = 0; k < a_dim_; ++k) {
        const float v = a[static_cast<size_t>(i) * a_dim_ + k];
        if (!std::isfinite(v)) {
          throw py::value_error("actions: env " + std::to_string(i) + ", component " + std::to_string(k) +
                                " is " + (std::isnan(v) ? "NaN" : "infinite") + " (no env was stepped)");
        }
      }
    }
    {
      py::gil_scoped_release nogil;
      arena_->execute([&] {
        for (size_t b = 0; b < batches_.size(); ++b) {
          batches_[b]->step(a + b * static_cast<size_t>(per_) * a_dim_);
        }
        if (atlas_) atlas_->draw(datas_.data());
      });
    }
    gather();
    fresh_ = false;
  }

  // Gymnasium's reset: a seed restarts every env's layout stream from (seed, env index), the
  // state a new env of that seed starts in; without one, a fresh env (just built or reseeded,
  // not stepped) stays as it is and any other starts new episodes from its streams.
  void reset(std::optional<uint64_t> seed) {
    std::lock_guard<std::mutex> lock(mutex_);
    check_open();
    if (!seed && fresh_) return;
    py::gil_scoped_release nogil;
    arena_->execute([&] {
      for (auto& b : batches_) {
        if (seed) {
          b->reseed(*seed);
        } else {
          b->reset_all();
        }
      }
    });
    observe_locked();
  }

  // The scripted expert's actions (N, A) from privileged state, as `hands expert`.
  py::array expert_actions() {
    std::lock_guard<std::mutex> lock(mutex_);
    check_open();
    py::array_t<float> out({static_cast<py::ssize_t>(n_), static_cast<py::ssize_t>(a_dim_)});
    float* p = out.mutable_data();
    for (size_t b = 0; b < batches_.size(); ++b) {
      batches_[b]->expert_actions(p + b * static_cast<size_t>(per_) * a_dim_);
    }
    return out;
  }

  // The atlas's current frames as one RGB image: rows = envs, columns = cameras (hands run's PNG).
  py::array render() {
    std::lock_guard<std::mutex> lock(mutex_);
    check_open();
    if (!atlas_) throw py::value_error("render: this env has no cameras (cameras=())");
    int gh = 0, gw = 0;
    const std::vector<uint8_t> rgb =
        render::grid_image(atlas_->obs(), n_, atlas_->num_cameras(), opt_.size, opt_.size, gh, gw);
    py::array_t<uint8_t> out({static_cast<py::ssize_t>(gh), static_cast<py::ssize_t>(gw), py::ssize_t{3}});
    std::memcpy(out.mutable_data(), rgb.data(), rgb.size());
    return out;
  }

  // Views of the env's own buffers, valid (and kept alive) as long as the views live; the values
  // change with every step and reset.
  static py::dict views(py::object self) {
    Env& e = self.cast<Env&>();
    const auto n = static_cast<py::ssize_t>(e.n_);
    const py::dtype boolean("bool");
    py::dict d;
    if (e.atlas_) {
      d["pixels"] = view(e.atlas_->obs(), {n, e.atlas_->num_cameras(), 3, e.opt_.size, e.opt_.size}, self);
    }
    d["proprio"] = view(e.proprio(), {n, e.p_dim_}, self);
    d["reward"] = view(e.reward(), {n}, self);
    d["terminated"] = view(e.terminated_.data(), {n}, self, boolean);
    d["truncated"] = view(e.truncated_.data(), {n}, self, boolean);
    d["success"] = view(e.success(), {n}, self, boolean);
    d["episode_success"] = view(e.episode_success(), {n}, self, boolean);
    d["first"] = view(e.first(), {n}, self, boolean);
    d["episode_step"] = view(e.episode_step(), {n}, self);
    return d;
  }

  void close() {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }

  // For bench/bench_python.py: `steps` agent steps driven from C++ on this very env, the actions
  // cycling through `pool` (K, N, A) as the Python driver's do; returns the wall seconds of the
  // loop (physics and rendering, as `hands run`'s).
  double cpp_loop(const FloatArray& pool, int64_t steps) {
    std::lock_guard<std::mutex> lock(mutex_);
    check_open();
    if (pool.ndim() != 3 || pool.shape(1) != n_ || pool.shape(2) != a_dim_ || pool.shape(0) < 1) {
      throw py::value_error("pool: expected shape (K, " + std::to_string(n_) + ", " + std::to_string(a_dim_) +
                            "), got " + shape_of(pool));
    }
    const float* p = pool.data();
    const size_t k = static_cast<size_t>(pool.shape(0)), stride = static_cast<size_t>(n_) * a_dim_;
    for (size_t i = 0; i < k * stride; ++i) {
      if (!std::isfinite(p[i])) throw py::value_error("pool: element " + std::to_string(i) + " is not finite");
    }
    py::gil_scoped_release nogil;
    Stopwatch watch;
    arena_->execute([&] {
      for (int64_t t = 0; t < steps; ++t) {
        const float* a = p + (static_cast<size_t>(t) % k) * stride;
        for (size_t b = 0; b < batches_.size(); ++b) {
          batches_[b]->step(a + b * static_cast<size_t>(per_) * a_dim_);
        }
        if (atlas_) atlas_->draw(datas_.data());
      }
    });
    const double secs = watch.seconds();
    gather();
    fresh_ = false;
    return secs;
  }

  int num_envs() const { return n_; }
  int action_dim() const { return a_dim_; }
  int proprio_dim() const { return p_dim_; }
  int num_cameras() const { return atlas_ ? atlas_->num_cameras() : 0; }
  int episode_steps() const { return batches_.front()->config().episode_steps; }
  int action_repeat() const { return batches_.front()->config().action_repeat; }
  bool closed() const { return closed_; }
  const EnvOptions& options() const { return opt_; }
  const std::vector<std::string>& distributions() const { return dist_names_; }
  int64_t instabilities() const {
    int64_t s = 0;
    for (const auto& b : batches_) s += b->instabilities();
    return s;
  }

 private:
  void check_open() const {
    if (closed_) throw py::value_error("the env is closed");
  }
  void observe() {
    py::gil_scoped_release nogil;
    observe_locked();
  }
  // Draws the current state (after construction or reset) and fills the per-step arrays.
  void observe_locked() {
    arena_->execute([&] {
      if (atlas_) atlas_->draw(datas_.data());
    });
    gather();
    fresh_ = true;
  }
  // terminated = the episode ended by the task's termination (success, the cube suite);
  // truncated = by the time limit. Several batches: their arrays gathered into the env's own.
  void gather() {
    for (size_t b = 0; b < batches_.size(); ++b) {
      const envs::Batch& bt = *batches_[b];
      const size_t at = b * static_cast<size_t>(per_);
      for (int i = 0; i < per_; ++i) {
        terminated_[at + i] = bt.done()[i] && bt.terminal()[i];
        truncated_[at + i] = bt.done()[i] && !bt.terminal()[i];
      }
      if (batches_.size() == 1) continue;
      std::copy_n(bt.proprio(), static_cast<size_t>(per_) * p_dim_, own_proprio_.begin() + at * p_dim_);
      std::copy_n(bt.reward(), per_, own_reward_.begin() + at);
      std::copy_n(bt.success(), per_, own_success_.begin() + at);
      std::copy_n(bt.episode_success(), per_, own_ep_success_.begin() + at);
      std::copy_n(bt.first(), per_, own_first_.begin() + at);
      std::copy_n(bt.episode_step(), per_, own_ep_step_.begin() + at);
    }
  }
  bool single() const { return batches_.size() == 1; }
  const float* proprio() const { return single() ? batches_[0]->proprio() : own_proprio_.data(); }
  const float* reward() const { return single() ? batches_[0]->reward() : own_reward_.data(); }
  const uint8_t* success() const { return single() ? batches_[0]->success() : own_success_.data(); }
  const uint8_t* episode_success() const {
    return single() ? batches_[0]->episode_success() : own_ep_success_.data();
  }
  const uint8_t* first() const { return single() ? batches_[0]->first() : own_first_.data(); }
  const int32_t* episode_step() const { return single() ? batches_[0]->episode_step() : own_ep_step_.data(); }

  EnvOptions opt_;
  std::unique_ptr<tbb::task_arena> arena_;
  std::vector<std::unique_ptr<envs::Batch>> batches_;  // one per distribution
  std::vector<std::string> dist_names_;                // (batches)
  std::vector<mjData*> datas_;                         // (N) every batch's, in env order
  std::unique_ptr<render::Atlas> atlas_;
  int n_ = 0, per_ = 0, a_dim_ = 0, p_dim_ = 0;
  std::vector<uint8_t> terminated_, truncated_;        // (N)
  // Several batches only: the gathered arrays.
  std::vector<float> own_proprio_, own_reward_;        // (N, P), (N)
  std::vector<uint8_t> own_success_, own_ep_success_, own_first_;  // (N)
  std::vector<int32_t> own_ep_step_;                   // (N)
  bool fresh_ = false, closed_ = false;
  std::mutex mutex_;
};

// A trained run's learner acting in evaluation mode (the mean action) on frame stacks it keeps,
// as Trainer::evaluate(): bit for bit when called on the run's evaluation envs in one batch.
class Policy {
 public:
  Policy(std::string dir, int threads, std::optional<int64_t> eval_index) : dir_(std::move(dir)) {
    arena_ = make_arena(threads);
    // The trainer builds its learner for max(envs, evaluation envs) at once; so does this.
    run_ = tools::load_run_policy(dir_);
    max_batch_ = run_.max_act_batch;
    eval_index_ = eval_index ? *eval_index : run_.evals - 1;
  }

  // Actions (n, A) for observations pixels (n, C, 3, H, W) uint8 (None without cameras),
  // proprio (n, P) float32 and first (n) bool (the observation starts an episode: its stack is
  // filled with it). A call where every env is first starts a rollout: step counter t = 0.
  py::array act(const py::object& pixels_obj, const FloatArray& proprio, const py::array_t<bool>& first) {
    std::lock_guard<std::mutex> lock(mutex_);
    const int C = static_cast<int>(run_.cameras.size()), H = run_.size, P = run_.proprio_dim;
    if (proprio.ndim() != 2 || proprio.shape(1) != P || proprio.shape(0) < 1) {
      throw py::value_error("proprio: expected shape (n, " + std::to_string(P) + "), got " + shape_of(proprio));
    }
    const int n = static_cast<int>(proprio.shape(0));
    std::optional<ByteArray> pixels;
    if (C > 0) {
      if (pixels_obj.is_none()) throw py::value_error("pixels: this policy sees cameras; pass obs[\"pixels\"]");
      const py::array raw = py::array::ensure(pixels_obj);
      if (!raw || raw.dtype().kind() != 'u' || raw.itemsize() != 1) {
        throw py::value_error("pixels: expected uint8 frames");
      }
      pixels = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(raw);
      const py::array& px = *pixels;
      if (px.ndim() != 5 || px.shape(0) != n || px.shape(1) != C || px.shape(2) != 3 || px.shape(3) != H ||
          px.shape(4) != H) {
        throw py::value_error("pixels: expected shape (" + std::to_string(n) + ", " + std::to_string(C) + ", 3, " +
                              std::to_string(H) + ", " + std::to_string(H) + ") (the policy's cameras " +
                              camera_list() + " at its size), got " + shape_of(px));
      }
    }
    if (first.ndim() != 1 || first.shape(0) != n) {
      throw py::value_error("first: expected shape (" + std::to_string(n) + ",), got " + shape_of(first));
    }
    const bool* f = first.data();
    bool all_first = true;
    for (int e = 0; e < n; ++e) all_first = all_first && f[e];
    const float* pp = proprio.data();
    for (size_t k = 0; k < static_cast<size_t>(n) * P; ++k) {
      if (!std::isfinite(pp[k])) throw py::value_error("proprio: element " + std::to_string(k) + " is not finite");
    }
    if (!stacks_ || stacks_->n != n) {
      if (!all_first) {
        throw py::value_error("first: a policy's first call (or one with another number of envs, here " +
                              std::to_string(n) + ") must have first=True for every env");
      }
      if (n > max_batch_) {
        max_batch_ = n;
        run_ = tools::load_run_policy(dir_, max_batch_);
      }
      stacks_ = std::make_unique<tools::FrameStacks>(n, C, run_.frame_stack, P, H, H);
    }
    if (all_first) t_ = 0;
    const size_t obs_env = static_cast<size_t>(C) * 3 * H * H;
    const uint8_t* px = pixels ? pixels->data() : nullptr;
    for (int e = 0; e < n; ++e) {
      stacks_->push(e, px ? px + e * obs_env : nullptr, pp + static_cast<size_t>(e) * P, f[e]);
    }
    py::array_t<float> out({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(run_.action_dim)});
    float* a = out.mutable_data();
    {
      py::gil_scoped_release nogil;
      arena_->execute([&] {
        run_.learner->act(a, stacks_->ptrs.data(), stacks_->proprio.data(), n, run_.agent_steps, true,
                          tools::eval_act_counter(eval_index_, t_));
      });
    }
    ++t_;
    return out;
  }

  const tools::RunPolicy& run() const { return run_; }
  int64_t eval_index() const { return eval_index_; }
  int step_counter() const { return t_; }
  const std::string& dir() const { return dir_; }

 private:
  std::string camera_list() const {
    std::string s;
    for (const std::string& c : run_.cameras) s += (s.empty() ? "" : ",") + c;
    return "(" + s + ")";
  }

  std::string dir_;
  std::unique_ptr<tbb::task_arena> arena_;
  tools::RunPolicy run_;
  int max_batch_ = 0;
  int64_t eval_index_ = 0;
  std::unique_ptr<tools::FrameStacks> stacks_;
  int t_ = 0;
  std::mutex mutex_;
};

}  // namespace hands::python

PYBIND11_MODULE(_hands, m) {
  using hands::python::Env;
  using hands::python::EnvOptions;
  using hands::python::Policy;
  m.doc() = "The compiled half of `import hands` (see hands/__init__.py).";
  hands::python::prepare_gl();
  // Bad input is a ValueError naming the key; any other failure the user can act on a RuntimeError.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const hands::ArgError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const hands::Error& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });
  m.def("task_names", &hands::envs::task_names, "Every task's name.");

  py::class_<EnvOptions>(m, "EnvOptions")
      .def(py::init<>())
      .def_readwrite("task", &EnvOptions::task)
      .def_readwrite("num_envs", &EnvOptions::num_envs)
      .def_readwrite("cameras", &EnvOptions::cameras)
      .def_readwrite("size", &EnvOptions::size)
      .def_readwrite("split", &EnvOptions::split)
      .def_readwrite("shift", &EnvOptions::shift)
      .def_readwrite("seed", &EnvOptions::seed)
      .def_readwrite("threads", &EnvOptions::threads)
      .def_readwrite("contexts", &EnvOptions::contexts)
      .def_readwrite("episode_steps", &EnvOptions::episode_steps)
      .def_readwrite("action_repeat", &EnvOptions::action_repeat)
      .def_readwrite("layouts", &EnvOptions::layouts)
      .def_readwrite("eval_index", &EnvOptions::eval_index);

  py::class_<Env>(m, "Env")
      .def(py::init<const EnvOptions&>())
      .def("step", &Env::step, py::arg("actions"))
      .def("reset", &Env::reset, py::arg("seed") = py::none())
      .def("expert_actions", &Env::expert_actions)
      .def("render", &Env::render)
      .def("views", &Env::views)
      .def("close", &Env::close)
      .def("_cpp_loop", &Env::cpp_loop, py::arg("pool"), py::arg("steps"))
      .def_property_readonly("num_envs", &Env::num_envs)
      .def_property_readonly("action_dim", &Env::action_dim)
      .def_property_readonly("proprio_dim", &Env::proprio_dim)
      .def_property_readonly("num_cameras", &Env::num_cameras)
      .def_property_readonly("episode_steps", &Env::episode_steps)
      .def_property_readonly("action_repeat", &Env::action_repeat)
      .def_property_readonly("closed", &Env::closed)
      .def_property_readonly("distributions", &Env::distributions)
      .def_property_readonly("instabilities", &Env::instabilities)
      .def_property_readonly("options", &Env::options);

  py::class_<Policy>(m, "Policy")
      .def(py::init<std::string, int, std::optional<int64_t>>(), py::arg("run_dir"), py::arg("threads") = 0,
           py::arg("eval_index") = py::none())
      .def("act", &Policy::act, py::arg("pixels"), py::arg("proprio"), py::arg("first"))
      .def_property_readonly("run_dir", &Policy::dir)
      .def_property_readonly("eval_index", &Policy::eval_index)
      .def_property_readonly("step_counter", &Policy::step_counter)
      .def_property_readonly("cameras", [](const Policy& p) { return p.run().cameras; })
      .def_property_readonly("size", [](const Policy& p) { return p.run().size; })
      .def_property_readonly("frame_stack", [](const Policy& p) { return p.run().frame_stack; })
      .def_property_readonly("proprio_dim", [](const Policy& p) { return p.run().proprio_dim; })
      .def_property_readonly("action_dim", [](const Policy& p) { return p.run().action_dim; })
      .def_property_readonly("action_repeat", [](const Policy& p) { return p.run().action_repeat; })
      .def_property_readonly("episode_steps", [](const Policy& p) { return p.run().episode_steps; })
      .def_property_readonly("agent_steps", [](const Policy& p) { return p.run().agent_steps; })
      .def_property_readonly("evaluations", [](const Policy& p) { return p.run().evals; })
      .def_property_readonly("config", [](const Policy& p) {
        py::dict d;
        for (const std::string& line : hands::tools::split_lines(p.run().config.resolved())) {
          const size_t eq = line.find('=');
          d[py::str(line.substr(0, eq))] = line.substr(eq + 1);
        }
        return d;
      });
}
