#include "tools/perf_suite.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "core/error.hpp"
#include "core/redirect.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "envs/batch.hpp"
#include "learn/agents/drqv2.hpp"
#include "learn/kernels/kernels.hpp"
#include "learn/nn/layers.hpp"
#include "learn/replay/replay.hpp"
#include "render/atlas.hpp"
#include "render/image_renderer.hpp"
#include "tools/perf_stats.hpp"
#include "tools/train.hpp"

namespace hands::tools::perf {

namespace {

namespace fs = std::filesystem;
namespace kn = hands::kernels;

constexpr const char* kTask = "button-press";
constexpr int kEnvs = 32;          // physics, rendering and agent-step batch
constexpr int kEncoderBatch = 32;  // reduced from the paper's 256 (time per repetition)
constexpr int kUpdateBatch = 32;

int g_threads = 1;  // the thread count of the benchmark running (set by Threads)

// Limits oneTBB to n threads (hands::ThreadLimit backed by a tbb::global_control, as in
// bench/bench_kernels.cpp).
class Threads {
 public:
  explicit Threads(int n)
      : limit_(n), control_(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(n)) {
    g_threads = n;
  }

 private:
  ThreadLimit limit_;
  tbb::global_control control_;
};

double cpu_now() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

double thread_cpu_now() {
  timespec t{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// The planted extra work: `cpu_seconds` of CPU spread over the benchmark's threads, each a
// dependent floating-point chain until its thread has used its share. Measured in CPU time, not
// wall time: on an oversubscribed machine a wall-clock spin would cost (wall / CPU share) times
// more CPU than the body's fraction and slow the process far more than planted (measured: a
// wall-clock "2 %" plant came out 33 % slower at load 30).
void plant_work(double cpu_seconds) {
  if (cpu_seconds <= 0) return;
  const int threads = g_threads;
  const double share = cpu_seconds / threads;
  tbb::parallel_for(
      0, threads,
      [share](int) {
        const double t0 = thread_cpu_now();
        volatile double x = 1.0;
        while (thread_cpu_now() - t0 < share) {
          double y = x;
          for (int i = 0; i < 2000; ++i) y = y * 1.0000001 + 1e-9;
          x = y;
        }
      },
      tbb::simple_partitioner());
}

// The peak microkernels of the CPU's best ISAs, independent of HANDS_KERNELS.
const kn::Table& fp32_calibration_table() {
  for (kn::Isa isa : {kn::Isa::avx512, kn::Isa::avx2}) {
    if (kn::isa_supported(isa)) return kn::table_for(isa);
  }
  return kn::table_for(kn::Isa::reference);
}
const kn::Table* bf16_calibration_table() {
  for (kn::Isa isa : {kn::Isa::amx, kn::Isa::avx512bf16}) {
    if (kn::isa_supported(isa) && kn::bf16_supported(kn::table_for(isa))) return &kn::table_for(isa);
  }
  return nullptr;
}

// GFLOP/s of one peak slice (a few ms) on `threads` oneTBB tasks.
double peak_slice(int threads, bool bf16) {
  const kn::Table& k = bf16 ? *bf16_calibration_table() : fp32_calibration_table();
  double (*peak)(int64_t) = bf16 ? k.bf16_peak : k.fma_peak;
  const int64_t iters = bf16 ? (k.isa == kn::Isa::amx ? 200'000 : 1'000'000) : 2'000'000;
  std::vector<double> flops(static_cast<size_t>(threads));
  Stopwatch w;
  tbb::parallel_for(0, threads, [&](int t) { flops[static_cast<size_t>(t)] = peak(iters); },
                    tbb::simple_partitioner());
  const double s = w.seconds();
  double total = 0;
  for (double f : flops) total += f;
  return total / s * 1e-9;
}

// The shared loop: `iterations` times a calibration slice, then one timed body (plus the planted
// work); a last calibration slice closes. Iteration i's normalised value is its rate over the mean
// of the calibrations just before and after it, times `scale`.
//   body() returns the work it did (its rate's numerator).
template <class Body, class Calibrate>
Result measure(int iterations, double plant, double scale, Body body, Calibrate calibrate) {
  Result r;
  std::vector<double> rates, cals, norms;
  double work = 0;
  double cal = calibrate();
  cals.push_back(cal);
  for (int i = 0; i < iterations; ++i) {
    const double c0 = cpu_now();
    Stopwatch w;
    const double done = body();
    plant_work(plant * (cpu_now() - c0));
    const double s = w.seconds();
    r.cpu_seconds += cpu_now() - c0;
    r.seconds += s;
    work += done;
    const double next = calibrate();
    cals.push_back(next);
    rates.push_back(done / s);
    norms.push_back(done / s / (0.5 * (cal + next)) * scale);
    cal = next;
  }
  r.iterations = iterations;
  r.rate = work / r.seconds;
  r.normalised = median(norms);
  r.calibration = median(cals);
  return r;
}

// One env stepped by hand, as bench/bench_physics.cpp's raw loop: the mocap and gripper driven by
// a random action every frame_skip mj_steps, nothing else.
struct RawLoop {
  envs::Batch batch{[] {
    envs::BatchConfig c;
    c.task = kTask;
    c.num_envs = 1;
    return c;
  }()};
  mjData* d = mj_copyData(nullptr, batch.model(), batch.data()[0]);
  Rng rng;
  explicit RawLoop(uint64_t stream) : rng(1, stream) {}
  ~RawLoop() { mj_deleteData(d); }
  RawLoop(const RawLoop&) = delete;
  RawLoop& operator=(const RawLoop&) = delete;

  int64_t steps(int agent_steps) {
    const auto& info = batch.task().info();
    const int skip = batch.config().frame_skip;
    for (int a = 0; a < agent_steps; ++a) {
      for (int k = 0; k < 3; ++k) {
        mjtNum& p = d->mocap_pos[3 * batch.robot().mocap + k];
        p = std::clamp(p + 0.01 * (2.0 * rng.uniform() - 1.0), info.hand_low[k], info.hand_high[k]);
      }
      const mjtNum grip = 2.0 * rng.uniform() - 1.0;
      d->ctrl[batch.robot().finger_ctrl[0]] = grip;
      d->ctrl[batch.robot().finger_ctrl[1]] = grip;
      for (int s = 0; s < skip; ++s) mj_step(batch.model(), d);
    }
    return int64_t{agent_steps} * skip;
  }
};

envs::BatchConfig batch_config(int n) {
  envs::BatchConfig c;
  c.task = kTask;
  c.num_envs = n;
  return c;
}

void random_actions(std::vector<float>& a, Rng& rng) {
  for (float& v : a) v = 2.f * rng.uniform() - 1.f;
}

bool mj_step_rate(double plant, Result& out, std::string&) {
  Threads t(1);
  RawLoop raw(1);
  out = measure(
      20, plant, 1.0, [&] { return static_cast<double>(raw.steps(100)); },
      [] { return peak_slice(1, false); });
  out.label = "1 thread, button-press";
  return true;
}

bool batch_physics(double plant, Result& out, std::string&) {
  Threads t(2);
  envs::Batch batch(batch_config(kEnvs));
  RawLoop raw0(1), raw1(2);
  std::vector<float> a(static_cast<size_t>(kEnvs) * batch.action_dim());
  Rng rng(2, 2);
  const int skip = batch.config().frame_skip;
  const double per_step = double(kEnvs) * batch.config().action_repeat;
  // Raw mj_step on both threads at once (2 x the 1-thread raw loop), in mj_steps/s.
  auto raw2 = [&] {
    int64_t steps[2] = {0, 0};
    Stopwatch w;
    tbb::parallel_for(0, 2, [&](int i) { steps[i] = (i == 0 ? raw0 : raw1).steps(32); }, tbb::simple_partitioner());
    return static_cast<double>(steps[0] + steps[1]) / w.seconds();
  };
  out = measure(
      20, plant, skip,  // env steps/s over (raw mj_steps/s / frame_skip)
      [&] {
        random_actions(a, rng);
        batch.step(a.data());
        return per_step;
      },
      raw2);
  out.counters["instabilities"] = static_cast<double>(batch.instabilities());
  out.label = "32 envs, 2 threads, button-press";
  return true;
}

// The physics batch stepped a little with random actions, so the rendered envs differ.
std::unique_ptr<envs::Batch> posed_batch() {
  auto batch = std::make_unique<envs::Batch>(batch_config(kEnvs));
  std::vector<float> a(static_cast<size_t>(kEnvs) * batch->action_dim());
  Rng rng(4, 4);
  for (int k = 0; k < 5; ++k) {
    random_actions(a, rng);
    batch->step(a.data());
  }
  return batch;
}

std::vector<int> cameras(const mjModel* m) {
  return {mj_name2id(m, mjOBJ_CAMERA, "h"), mj_name2id(m, mjOBJ_CAMERA, "3")};
}

bool atlas_paired(double plant, Result& out, std::string&) {
  Threads t(2);
  auto batch = posed_batch();
  const std::vector<int> cams = cameras(batch->model());
  const int c = static_cast<int>(cams.size());
  render::Atlas atlas(batch->model(), kEnvs, cams, render::AtlasConfig{});
  render::ImageRenderer single(batch->model(), 84, 84);
  std::vector<uint8_t> image(3 * 84 * 84);
  const double images = double(kEnvs) * c;
  auto baseline = [&] {  // images/s of one-at-a-time rendering, the same step
    Stopwatch w;
    for (int e = 0; e < kEnvs; ++e) {
      for (int k = 0; k < c; ++k) single.render(image.data(), batch->data()[e], cams[static_cast<size_t>(k)]);
    }
    return images / w.seconds();
  };
  atlas.draw(batch->data());  // warm-up: shaders, static layer
  baseline();
  out = measure(
      6, plant, 1.0,
      [&] {
        atlas.draw(batch->data());
        return images;
      },
      baseline);
  out.label = "32 envs x (h, 3), 84 x 84, default atlas (2 contexts)";
  return true;
}

bool agent_step(double plant, Result& out, std::string&) {
  Threads t(2);
  envs::Batch batch(batch_config(kEnvs));
  const std::vector<int> cams = cameras(batch.model());
  render::Atlas atlas(batch.model(), kEnvs, cams, render::AtlasConfig{});
  std::vector<float> a(static_cast<size_t>(kEnvs) * batch.action_dim());
  Rng rng(3, 3);
  double physics = 0, render = 0;
  auto step = [&] {
    random_actions(a, rng);
    Stopwatch w;
    batch.step(a.data());
    physics += w.seconds();
    w.reset();
    atlas.draw(batch.data());
    render += w.seconds();
    return double(kEnvs) * batch.config().action_repeat;  // frames (env steps)
  };
  step();  // warm-up
  physics = render = 0;
  out = measure(8, plant, 1.0, step, [] { return peak_slice(2, false); });
  out.counters["physics_share"] = physics / (physics + render);
  out.label = "32 envs, 2 threads, atlas of h + 3";
  return true;
}

std::vector<float> random_vec(size_t n, uint64_t stream, float scale) {
  Rng rng(7, stream);
  std::vector<float> v(n);
  for (float& x : v) x = scale * (2.0f * rng.uniform() - 1.0f);
  return v;
}

bool bf16_usable(std::string& why) {
  if (!kn::bf16_supported(kn::table())) {
    why = std::string("the kernel table ") + kn::table().name + " has no bf16 entries";
    return false;
  }
  if (!bf16_calibration_table()) {
    why = "no bf16 peak on this CPU";
    return false;
  }
  return true;
}

bool encoder(kn::Precision p, double plant, Result& out, std::string& why) {
  const bool bf16 = p == kn::Precision::bf16;
  if (bf16 && !bf16_usable(why)) return false;
  Threads t(2);
  learn::ParamStore ps;
  learn::Encoder::Config cfg;
  cfg.precision = p;
  const learn::Encoder enc(ps, cfg);
  ps.finalize();
  enc.init(ps, 1, 0);
  learn::Encoder::Acts acts(enc, kEncoderBatch);
  std::vector<uint8_t> obs(static_cast<size_t>(kEncoderBatch) * 84 * 84 * 9);
  for (size_t i = 0; i < obs.size(); ++i) obs[i] = static_cast<uint8_t>(i * 2654435761u >> 24);
  const auto dout = random_vec(static_cast<size_t>(kEncoderBatch) * enc.out_dim(), 5, 1e-3f);
  // FLOPs: conv1 forward + weight gradient, convs 2-4 forward + input + weight gradients.
  static const int in[] = {84, 41, 39, 37};
  double flops = 0;
  for (int l = 0; l < 4; ++l) {
    const kn::Conv3x3Dims d = kn::make_conv3x3_dims(in[l], in[l], l == 0 ? 9 : 32, 32, l == 0 ? 2 : 1);
    flops += 2.0 * kEncoderBatch * d.oh * d.ow * d.cout * 9.0 * d.cin * (l == 0 ? 2.0 : 3.0);
  }
  auto body = [&] {
    enc.forward(ps, acts, obs.data(), kEncoderBatch);
    enc.backward(ps, acts, dout.data());
    return flops * 1e-9;  // GFLOP
  };
  body();  // warm-up
  out = measure(8, plant, 100.0, body, [bf16] { return peak_slice(2, bf16); });
  out.label = std::string(kn::table().name) + " " + kn::precision_name(p) + " batch=" + std::to_string(kEncoderBatch);
  return true;
}

// A replay of 2 envs with random frames, enough for any batch (as bench/bench_update.cpp).
std::unique_ptr<learn::Replay> random_replay(const learn::AgentConfig& a) {
  learn::ReplayConfig c;
  c.capacity = 2 * 150;
  c.num_envs = 2;
  c.cameras = static_cast<int>(a.spec.cameras.size());
  c.height = a.height;
  c.width = a.width;
  auto r = std::make_unique<learn::Replay>(
      c, (fs::temp_directory_path() / ("hands_perf_replay_" + std::to_string(::getpid()) + ".bin")).string());
  Rng rng(1, 1);
  learn::fill_random(*r, rng, 150, {60, 110});
  return r;
}

bool update(const std::string& preset, kn::Precision p, double plant, Result& out, std::string& why) {
  const bool bf16 = p == kn::Precision::bf16;
  if (bf16 && !bf16_usable(why)) return false;
  Threads t(2);
  learn::AgentConfig cfg;
  cfg.spec = learn::agent_preset(preset, learn::task_regularisers("soccer"));
  cfg.batch = kUpdateBatch;
  cfg.precision = p;
  learn::Agent agent(cfg);
  auto replay = random_replay(cfg);
  Rng rng(2, 2);
  int64_t updates = 0;
  const double gflop = agent.update_flops() * 1e-9;
  auto body = [&] {
    agent.update(*replay, rng, 100000, updates);
    ++updates;
    return gflop;
  };
  body();  // warm-up
  out = measure(3, plant, 100.0, body, [bf16] { return peak_slice(2, bf16); });
  // The raw figure in updates/s; normalised stays % of the peak's bound.
  out.counters["GFLOPS"] = out.rate;
  out.counters["GFLOP_per_update"] = gflop;
  out.rate /= gflop;
  out.label = preset + " " + kn::table().name + " " + kn::precision_name(p) + " batch=" + std::to_string(kUpdateBatch);
  return true;
}

bool train_frames(double plant, Result& out, std::string&) {
  Threads t(2);
  const std::string dir = (fs::temp_directory_path() / ("hands_perf_train_" + std::to_string(::getpid()))).string();
  constexpr int kFrames = 240;
  auto body = [&] {
    fs::remove_all(dir);
    Args a = train_args();
    a.parse({"task=button-press", "agent=h+p", "frames=" + std::to_string(kFrames), "seed_frames=160",
             "eval_every=0", "eval_episodes=1", "episode_steps=25", "envs=4", "batch=16",
             "replay_capacity=1000", "checkpoint_every=0", "run_dir=" + dir});
    const StdoutToStderr quiet;
    if (train(a) != 0) throw Error("perf: hands train failed in train/frames");
    return double(kFrames);
  };
  out = measure(1, plant, 1.0, body, [] { return peak_slice(2, false); });
  fs::remove_all(dir);
  out.label = "h+p, 4 envs, batch 16, 240 frames (160 seed), end to end";
  return true;
}

std::vector<Headline> make_suite() {
  std::vector<Headline> s;
  s.push_back({"physics/mj_step", "mj_steps/s", "mj_steps/s per GFLOP/s of FMA peak", "GFLOP/s (FMA peak, 1 thread)",
               "raw mj_step of button-press, 1 thread", mj_step_rate});
  s.push_back({"physics/batch", "env_steps/s", "x of raw mj_step/frame_skip on 2 threads",
               "mj_steps/s (raw, 2 threads)", "envs::Batch, 32 envs, 2 threads", batch_physics});
  s.push_back({"render/atlas", "images/s", "x of one-at-a-time (paired)", "images/s (one at a time)",
               "tiled atlas, 32 envs x 2 cameras, 84 x 84", atlas_paired});
  s.push_back({"step/agent", "frames/s", "frames/s per GFLOP/s of FMA peak", "GFLOP/s (FMA peak, 2 threads)",
               "physics + atlas, 32 envs, 2 threads", agent_step});
  for (kn::Precision p : {kn::Precision::fp32, kn::Precision::bf16}) {
    const bool bf16 = p == kn::Precision::bf16;
    const std::string peak = bf16 ? "bf16 peak" : "FMA peak";
    s.push_back({std::string("kernels/encoder/") + kn::precision_name(p), "GFLOP/s", "% of " + peak,
                 "GFLOP/s (" + peak + ", 2 threads)", "encoder forward + backward, batch 32, 2 threads",
                 [p](double plant, Result& r, std::string& why) { return encoder(p, plant, r, why); }});
  }
  // The preset families: one camera (h+p) and two cameras with the VIB (h+3+p+vib3; h+3+p is the
  // same network without the VIB head and costs within 2 % of it, README "Measured").
  for (const char* preset : {"h+p", "h+3+p+vib3"}) {
    for (kn::Precision p : {kn::Precision::fp32, kn::Precision::bf16}) {
      const bool bf16 = p == kn::Precision::bf16;
      const std::string peak = bf16 ? "bf16 peak" : "FMA peak";
      s.push_back({std::string("update/") + preset + "/" + kn::precision_name(p), "updates/s",
                   "% of the " + peak + " bound", "GFLOP/s (" + peak + ", 2 threads)",
                   std::string("DrQ-v2 update, ") + preset + ", batch 32, 2 threads",
                   [p, name = std::string(preset)](double plant, Result& r, std::string& why) {
                     return update(name, p, plant, r, why);
                   }});
    }
  }
  s.push_back({"train/frames", "frames/s", "frames/s per GFLOP/s of FMA peak", "GFLOP/s (FMA peak, 2 threads)",
               "hands train end to end, h+p, 4 envs, batch 16, 240 frames", train_frames});
  return s;
}

}  // namespace

const std::vector<Headline>& headline_suite() {
  static const std::vector<Headline> suite = make_suite();
  return suite;
}

std::map<std::string, double> planted_slowdowns() {
  std::map<std::string, double> out;
  const char* env = std::getenv("HANDS_PERF_PLANT");
  if (!env || !*env) return out;
  std::string s = env;
  size_t start = 0;
  while (start <= s.size()) {
    const size_t end = std::min(s.find(',', start), s.size());
    const std::string item = s.substr(start, end - start);
    const size_t colon = item.rfind(':');
    if (colon == std::string::npos) throw ArgError("HANDS_PERF_PLANT", "'" + item + "' is not name:fraction");
    const std::string name = item.substr(0, colon);
    const std::string frac = item.substr(colon + 1);
    char* rest = nullptr;
    const double f = std::strtod(frac.c_str(), &rest);
    if (frac.empty() || *rest != '\0' || !(f >= 0 && f <= 10)) {
      throw ArgError("HANDS_PERF_PLANT", "'" + frac + "' in '" + item + "' is not a fraction in [0, 10]");
    }
    bool known = false;
    for (const auto& h : headline_suite()) known = known || h.name == name;
    if (!known) throw ArgError("HANDS_PERF_PLANT", "'" + name + "' is not a headline benchmark (hands perf run list=true)");
    out[name] = f;
    start = end + 1;
  }
  return out;
}

}  // namespace hands::tools::perf
