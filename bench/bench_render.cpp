// Rendering benchmark: the tiled atlas against one-image-at-a-time rendering (one mjr_render and
// one mjr_readPixels per image, one thread), N = 32 envs x 2 cameras at 84 x 84, same scene and
// settings, in the same run.
//
// llvmpipe reads LP_NUM_THREADS once per process, so every benchmark case runs its renderer in a
// child process forked for it (with its own LP_NUM_THREADS) and driven over a pipe: the parent asks
// for one step (all N x C images), the child draws it and answers with the seconds it took, which
// the parent reports as manual time. The parent itself never makes a GL context.
//
//   HANDS_SCENE=path.xml   model to draw (default envs/assets/button_press.xml, else the test scene)
//   HANDS_RENDER_PNG=path  write a PNG grid of the atlas's first step
//
// Cases: baseline/lp:L (plain mjr_render + mjr_readPixels per image, what per-env renderers do
// today), baseline_culled (the same with the atlas's frustum culling, to separate the two
// effects), atlas/<target>/contexts:K/flush:F/lp:L (culling and static layer on; window_nolayer:
// culling only; window_plain: tiling alone). At the end it prints
// every case's median images/s over the best baseline/lp:L median, on stderr (standard output
// stays one valid JSON document under --benchmark_format=json).
// On a shared machine use --benchmark_enable_random_interleaving=true.
//
//   bench_render --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//                --benchmark_out=render.json --benchmark_out_format=json   (one command line)
#include <benchmark/benchmark.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "core/rng.hpp"
#include "core/timer.hpp"
#include "render/atlas.hpp"
#include "render/image_renderer.hpp"

namespace {

using hands::render::Atlas;
using hands::render::AtlasConfig;
using hands::render::AtlasTimes;
using hands::render::Target;

constexpr int kEnvs = 32;
constexpr int kWidth = 84;
constexpr int kHeight = 84;
constexpr int kStepsPerRun = 6;  // fixed, so every repetition is one timed run (no probe runs)

std::string scene_path() {
  if (const char* p = std::getenv("HANDS_SCENE")) return p;
  const std::string real = HANDS_SOURCE_DIR "/envs/assets/button_press.xml";
  if (std::filesystem::exists(real)) return real;
  return HANDS_SOURCE_DIR "/tests/render/data/scene.xml";
}

// The scene with kEnvs envs, each a little perturbed from the initial state so the tiles differ.
struct World {
  hands::render::ModelPtr model;
  std::vector<mjData*> datas;  // (kEnvs)
  std::vector<int> cameras;    // (2): wrist "h" and third-person "3" if present, else ids 0, 1

  World() {
    const std::string path = scene_path();
    char err[1000] = "";
    model.reset(mj_loadXML(path.c_str(), nullptr, err, sizeof(err)));
    if (!model) throw std::runtime_error("load " + path + ": " + err);
    for (int e = 0; e < kEnvs; ++e) {
      mjData* d = mj_makeData(model.get());
      hands::Rng rng(2024, uint64_t(e));
      for (int i = 0; i < model->nq; ++i) d->qpos[i] += rng.uniform(-0.05, 0.05);
      mj_forward(model.get(), d);
      datas.push_back(d);
    }
    const int h = mj_name2id(model.get(), mjOBJ_CAMERA, "h");
    const int t = mj_name2id(model.get(), mjOBJ_CAMERA, "3");
    cameras = (h >= 0 && t >= 0) ? std::vector<int>{h, t} : std::vector<int>{0, 1};
    if (model->ncam < 2) throw std::runtime_error(path + ": needs two cameras");
  }
  ~World() {
    for (mjData* d : datas) mj_deleteData(d);
  }
};

// What a child renders: the atlas with a config, or the one-at-a-time baseline.
struct Case {
  bool atlas = true;
  bool baseline_cull = false;  // give the baseline the atlas's frustum culling too
  hands::render::LodConfig lod;  // the baseline's level of detail (the atlas's is cfg.lod)
  int lp_threads = 0;
  AtlasConfig cfg;
};

// Messages from parent to child.
enum : char { kStep = 's', kResetTimes = 'r', kTimes = 't', kQuit = 'q' };

void write_all(int fd, const void* p, size_t n) {
  const char* c = static_cast<const char*>(p);
  while (n > 0) {
    const ssize_t k = ::write(fd, c, n);
    if (k <= 0) throw std::runtime_error("pipe write failed");
    c += k;
    n -= size_t(k);
  }
}
bool read_all(int fd, void* p, size_t n) {
  char* c = static_cast<char*>(p);
  while (n > 0) {
    const ssize_t k = ::read(fd, c, n);
    if (k <= 0) return false;
    c += k;
    n -= size_t(k);
  }
  return true;
}

// CPU seconds of every thread of this process (a child: its renderer's threads and TBB's).
double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// The child: build the renderer, then serve steps until told to quit. Per step it answers with
// the wall seconds and the CPU seconds the step took.
[[noreturn]] void child_main(const Case& cs, int in, int out) {
  int status = 0;
  try {
    hands::render::set_llvmpipe_threads(cs.lp_threads);
    World world;
    const int c = int(world.cameras.size());
    std::unique_ptr<Atlas> atlas;
    std::unique_ptr<hands::render::ImageRenderer> single;
    std::vector<uint8_t> obs(size_t(kEnvs) * c * 3 * kHeight * kWidth);  // (N, C, 3, H, W)
    if (cs.atlas) {
      atlas = std::make_unique<Atlas>(world.model.get(), kEnvs, world.cameras, cs.cfg);
    } else {
      single = std::make_unique<hands::render::ImageRenderer>(world.model.get(), kWidth, kHeight,
                                                               cs.baseline_cull, cs.lod);
    }
    auto step = [&] {
      if (atlas) {
        atlas->draw(world.datas.data());
      } else {
        for (int e = 0; e < kEnvs; ++e) {
          for (int k = 0; k < c; ++k) {
            single->render(obs.data() + (size_t(e) * c + k) * 3 * kHeight * kWidth, world.datas[e],
                           world.cameras[k]);
          }
        }
      }
    };
    step();  // warm-up: llvmpipe compiles its shaders on first use
    if (atlas) {
      if (const char* png = std::getenv("HANDS_RENDER_PNG")) {
        hands::render::write_grid_png(png, atlas->obs(), kEnvs, c, kHeight, kWidth);
      }
    }
    const char ok = 1;
    write_all(out, &ok, 1);
    char cmd;
    while (read_all(in, &cmd, 1) && cmd != kQuit) {
      if (cmd == kStep) {
        const double c0 = process_cpu_seconds();
        hands::Stopwatch sw;
        step();
        const double s[2] = {sw.seconds(), process_cpu_seconds() - c0};
        write_all(out, s, sizeof(s));
      } else if (cmd == kResetTimes) {
        if (atlas) atlas->reset_times();
      } else if (cmd == kTimes) {
        const AtlasTimes t = atlas ? atlas->times() : AtlasTimes{};
        write_all(out, &t, sizeof(t));
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_render child: %s\n", e.what());
    status = 1;
  }
  std::_Exit(status);
}

// A forked child serving one Case.
class Child {
 public:
  explicit Child(const Case& cs) {
    int to_child[2], from_child[2];
    if (::pipe(to_child) != 0 || ::pipe(from_child) != 0) throw std::runtime_error("pipe failed");
    std::fflush(nullptr);
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      ::close(to_child[1]);
      ::close(from_child[0]);
      child_main(cs, to_child[0], from_child[1]);
    }
    ::close(to_child[0]);
    ::close(from_child[1]);
    to_ = to_child[1];
    from_ = from_child[0];
    char ok = 0;
    ready_ = read_all(from_, &ok, 1) && ok == 1;
  }
  ~Child() {
    const char q = kQuit;
    if (ready_) write_all(to_, &q, 1);
    ::close(to_);
    ::close(from_);
    int status = 0;
    ::waitpid(pid_, &status, 0);
  }
  bool ready() const { return ready_; }
  double step() {
    const char s = kStep;
    write_all(to_, &s, 1);
    double t[2] = {0, 0};
    if (!read_all(from_, t, sizeof(t))) throw std::runtime_error("child died");
    cpu_ += t[1];
    return t[0];
  }
  double cpu_seconds() const { return cpu_; }  // summed over step()
  void reset_times() {
    const char r = kResetTimes;
    write_all(to_, &r, 1);
  }
  AtlasTimes times() {
    const char t = kTimes;
    write_all(to_, &t, 1);
    AtlasTimes out;
    if (!read_all(from_, &out, sizeof(out))) throw std::runtime_error("child died");
    return out;
  }

 private:
  pid_t pid_ = -1;
  double cpu_ = 0;
  int to_ = -1;
  int from_ = -1;
  bool ready_ = false;
};

// images/s of every repetition, by case name, for the ratio summary.
std::map<std::string, std::vector<double>>& rates() {
  static std::map<std::string, std::vector<double>> r;
  return r;
}

std::map<std::string, std::vector<double>>& cpu_us() {
  static std::map<std::string, std::vector<double>> r;
  return r;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void run_case(benchmark::State& state, const Case& cs, const std::string& name) {
  Child child(cs);
  if (!child.ready()) {
    state.SkipWithError("renderer child failed to start (see stderr)");
    return;
  }
  child.reset_times();
  double seconds = 0;
  for (auto _ : state) {
    const double t = child.step();
    seconds += t;
    state.SetIterationTime(t);
  }
  const double images = double(kEnvs) * 2 * double(state.iterations());
  const double rate = images / seconds;
  rates()[name].push_back(rate);
  state.counters["images_per_s"] = rate;
  // CPU time per image whatever the load: on a shared machine wall time also holds other
  // processes' turns on the cores.
  state.counters["cpu_us_per_image"] = 1e6 * child.cpu_seconds() / images;
  cpu_us()[name].push_back(1e6 * child.cpu_seconds() / images);
  state.counters["lp_threads"] = cs.lp_threads;
  if (cs.atlas) {
    const AtlasTimes t = child.times();
    const double per = 1e6 / double(std::max<int64_t>(t.draws, 1));
    state.counters["contexts"] = cs.cfg.contexts;
    state.counters["flush_every"] = cs.cfg.flush_every;
    state.counters["scene_us"] = t.scene * per;
    state.counters["render_us"] = t.render * per;
    state.counters["finish_us"] = t.finish * per;
    state.counters["detile_us"] = t.detile * per;
    state.counters["step_us"] = t.total * per;
  }
}

// A paired run: the baseline and an atlas case step in turn, each in its own child, so load from
// other processes on a shared machine hits both alike; reports both rates and their ratio.
// (pair_lod/ cases pair full detail, as "baseline", with level of detail, as "atlas".)
void run_pair(benchmark::State& state, const Case& base, const Case& atlas, const std::string& name) {
  Child b(base), a(atlas);
  if (!b.ready() || !a.ready()) {
    state.SkipWithError("renderer child failed to start (see stderr)");
    return;
  }
  a.reset_times();
  double tb = 0, ta = 0;
  for (auto _ : state) {
    tb += b.step();
    const double t = a.step();
    ta += t;
    state.SetIterationTime(t);
  }
  const double images = double(kEnvs) * 2 * double(state.iterations());
  rates()["pair_ratio " + name].push_back(tb / ta);
  state.counters["atlas_images_per_s"] = images / ta;
  state.counters["baseline_images_per_s"] = images / tb;
  state.counters["ratio"] = tb / ta;
  state.counters["baseline_cpu_us_per_image"] = 1e6 * b.cpu_seconds() / images;
  state.counters["atlas_cpu_us_per_image"] = 1e6 * a.cpu_seconds() / images;
  rates()["pair_cpu_ratio " + name].push_back(b.cpu_seconds() / a.cpu_seconds());
  const AtlasTimes t = a.times();
  const double per = 1e6 / double(std::max<int64_t>(t.draws, 1));
  state.counters["scene_us"] = t.scene * per;
  state.counters["render_us"] = t.render * per;
  state.counters["finish_us"] = t.finish * per;
  state.counters["detile_us"] = t.detile * per;
  state.counters["step_us"] = t.total * per;
}

// After the run: every case's median images/s and its ratio to the best baseline/lp:L median
// (printed, since a benchmark cannot run last under random interleaving). To stderr: standard
// output is the benchmark report, which must stay valid JSON under --benchmark_format=json.
void print_summary() {
  double best = 0;
  std::string best_name;
  for (const auto& [name, v] : rates()) {
    if (name.rfind("baseline/", 0) == 0 && median(v) > best) {
      best = median(v);
      best_name = name;
    }
  }
  std::fprintf(stderr, "\nmedian images/s and ratio to the best one-at-a-time baseline (%s, %.0f images/s):\n",
              best == 0 ? "not run" : best_name.c_str(), best);
  for (const auto& [name, v] : rates()) {
    if (name.rfind("pair_ratio ", 0) == 0) {
      std::fprintf(stderr, "  %-48s paired ratio x%.2f, CPU-time ratio x%.2f  (%zu runs)\n", name.c_str() + 11,
                   median(v), median(rates()["pair_cpu_ratio " + name.substr(11)]), v.size());
      continue;
    }
    if (name.rfind("pair_cpu_ratio ", 0) == 0) continue;
    std::fprintf(stderr, "  %-48s %8.0f images/s  x%.2f  %7.0f CPU us/image  (%zu runs)\n", name.c_str(), median(v),
                best > 0 ? median(v) / best : 0.0, median(cpu_us()[name]), v.size());
  }
}

void register_all() {
  std::vector<std::pair<std::string, Case>> cases;
  for (int lp : {0, 1, 2}) {
    Case b;
    b.atlas = false;
    b.lp_threads = lp;
    cases.emplace_back("baseline/lp:" + std::to_string(lp), b);
  }
  for (int lp : {0, 1, 2}) {
    for (int contexts : {1, 2}) {
      for (int flush : {0, 1}) {
        Case a;
        a.lp_threads = lp;
        a.cfg.contexts = contexts;
        a.cfg.flush_every = flush;
        cases.emplace_back("atlas/window/contexts:" + std::to_string(contexts) + "/flush:" + std::to_string(flush) +
                               "/lp:" + std::to_string(lp),
                           a);
      }
    }
  }
  for (int contexts : {1, 2}) {
    Case a;
    a.cfg.target = Target::kOffscreen;
    a.cfg.contexts = contexts;
    a.cfg.flush_every = 1;
    cases.emplace_back("atlas/fbo/contexts:" + std::to_string(contexts) + "/flush:1/lp:0", a);
  }
  for (int contexts : {1, 2}) {
    // Tiling alone (no culling, no static layer), and with culling but no static layer.
    Case a;
    a.cfg.contexts = contexts;
    a.cfg.flush_every = 1;
    a.cfg.static_layer = false;
    cases.emplace_back("atlas/window_nolayer/contexts:" + std::to_string(contexts) + "/flush:1/lp:0", a);
    a.cfg.cull = false;
    cases.emplace_back("atlas/window_plain/contexts:" + std::to_string(contexts) + "/flush:1/lp:0", a);
  }
  {
    Case b;
    b.atlas = false;
    b.baseline_cull = true;
    cases.emplace_back("baseline_culled/lp:0", b);
  }
  {
    // Full detail (level of detail off, render/lod.hpp) for the baseline and the default atlas.
    Case b;
    b.atlas = false;
    b.lod.enabled = false;
    cases.emplace_back("baseline_full/lp:0", b);
    Case a;
    a.cfg.lod.enabled = false;
    cases.emplace_back("atlas_full/window/contexts:2/flush:4/lp:0", a);
  }
  // Paired runs against baseline/lp:0 (all baselines measure alike: LP_NUM_THREADS does not help
  // one 84 x 84 image).
  {
    Case base;
    base.atlas = false;
    struct P { int contexts, flush, lp; bool cull, layer; };
    for (P p : {P{2, 4, 0, true, true}, P{1, 4, 0, true, true}, P{1, 1, 0, true, true}, P{2, 1, 0, true, true}, P{1, 0, 1, true, true}, P{2, 0, 1, true, true},
                P{2, 1, 1, true, true}, P{1, 4, 0, false, false}, P{2, 4, 0, false, false}}) {
      Case a;
      a.lp_threads = p.lp;
      a.cfg.contexts = p.contexts;
      a.cfg.flush_every = p.flush;
      a.cfg.cull = p.cull;
      a.cfg.static_layer = p.layer;
      const std::string name = std::string("pair/") + (p.cull ? "window" : "window_plain") + "/contexts:" +
                               std::to_string(p.contexts) + "/flush:" + std::to_string(p.flush) +
                               "/lp:" + std::to_string(p.lp);
      benchmark::RegisterBenchmark(name.c_str(), [base, a, name](benchmark::State& s) { run_pair(s, base, a, name); })
          ->UseManualTime()
          ->Iterations(kStepsPerRun)
          ->Unit(benchmark::kMillisecond);
    }
  }
  // What level of detail gains: full detail against LOD, same renderer, stepping in turn; and its
  // parts (planes alone, tessellation alone) for the atlas.
  {
    Case full, lod;
    full.atlas = lod.atlas = false;
    full.lod.enabled = false;
    const std::string name = "pair_lod/baseline/lp:0";
    benchmark::RegisterBenchmark(name.c_str(), [full, lod, name](benchmark::State& s) { run_pair(s, full, lod, name); })
        ->UseManualTime()
        ->Iterations(kStepsPerRun)
        ->Unit(benchmark::kMillisecond);
    Case afull;
    afull.cfg.lod.enabled = false;
    for (int part = 0; part < 3; ++part) {
      Case a;
      a.cfg.lod.flat_planes = part != 2;
      a.cfg.lod.tessellation = part != 1;
      const std::string an = std::string("pair_lod/atlas") + (part == 0 ? "" : part == 1 ? "_planes" : "_tessellation") +
                             "/contexts:2/flush:4/lp:0";
      benchmark::RegisterBenchmark(an.c_str(), [afull, a, an](benchmark::State& s) { run_pair(s, afull, a, an); })
          ->UseManualTime()
          ->Iterations(kStepsPerRun)
          ->Unit(benchmark::kMillisecond);
    }
  }
  for (const auto& [name, cs] : cases) {
    benchmark::RegisterBenchmark(name.c_str(), [cs = cs, name = name](benchmark::State& s) { run_case(s, cs, name); })
        ->UseManualTime()
        ->Iterations(kStepsPerRun)
        ->Unit(benchmark::kMillisecond);
  }
}

}  // namespace

int main(int argc, char** argv) {
  register_all();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  print_summary();
  return 0;
}
