#include "tools/dagger.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstddef>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <vector>

#include "core/checkpoint.hpp"
#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "core/plot.hpp"
#include "core/progress.hpp"
#include "core/rng.hpp"
#include "core/threads.hpp"
#include "core/timer.hpp"
#include "envs/batch.hpp"
#include "learn/agents/drq.hpp"
#include "learn/nn/resnet.hpp"
#include "render/atlas.hpp"
#include "tools/cameras.hpp"
#include "tools/eval_tally.hpp"
#include "tools/common.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// The dataset file.

namespace {

constexpr uint64_t kMagic = 0x3152474741444e48ull;  // "HNDAGGR1"
constexpr uint64_t kHeaderBytes = 4096;

struct Header {
  uint64_t magic;
  int64_t capacity;
  int32_t height, width, proprio, action;
  int64_t rows;  // committed valid rows
};

std::string gib(double bytes) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.2f GiB", bytes / (1024.0 * 1024.0 * 1024.0));
  return buf;
}

uint64_t image_bytes(const DaggerDataset::Dims& d) { return uint64_t(d.height) * uint64_t(d.width) * 3; }
uint64_t float_bytes(const DaggerDataset::Dims& d) { return sizeof(float) * uint64_t(d.proprio + d.action); }

}  // namespace

uint64_t DaggerDataset::file_bytes(const Dims& d) {
  return kHeaderBytes + uint64_t(d.capacity) * (image_bytes(d) + float_bytes(d));
}

DaggerDataset::DaggerDataset(const std::string& path, const Dims& dm, bool reopen, int64_t need_rows)
    : path_(path), d_(dm), bytes_(file_bytes(dm)) {
  if (d_.capacity < 1) throw Error(path_ + ": a dataset needs at least one row");
  const Header want{kMagic, d_.capacity, d_.height, d_.width, d_.proprio, d_.action, 0};
  if (reopen) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CLOEXEC);
    if (fd_ < 0) throw Error(path_ + ": dataset file to resume from is missing (" + std::strerror(errno) + ")");
    struct stat st {};
    Header have{};
    if (::fstat(fd_, &st) != 0 || uint64_t(st.st_size) != bytes_ ||
        ::pread(fd_, &have, sizeof(have), 0) != ssize_t(sizeof(have)) ||
        std::memcmp(&have, &want, offsetof(Header, rows)) != 0) {
      ::close(fd_);
      fd_ = -1;
      throw Error(path_ + ": dataset file does not match this run (truncated, or made for other sizes)");
    }
    if (have.rows < need_rows || have.rows > d_.capacity) {
      ::close(fd_);
      fd_ = -1;
      throw Error(path_ + ": dataset file holds " + std::to_string(have.rows) + " committed rows but the checkpoint needs " +
                  std::to_string(need_rows) + " (corrupt or from another run)");
    }
  } else {
    // Checked before anything is allocated: the need and what the disk has.
    const fs::path dir = fs::path(path_).parent_path().empty() ? fs::path(".") : fs::path(path_).parent_path();
    struct statvfs vfs {};
    if (::statvfs(dir.c_str(), &vfs) == 0) {
      const double free_bytes = double(vfs.f_bavail) * double(vfs.f_frsize);
      if (double(bytes_) > free_bytes) {
        throw ArgError("episodes_per_round",
                       "the DAgger dataset needs " + gib(double(bytes_)) + " (" + std::to_string(d_.capacity) +
                           " rows of " + std::to_string(d_.height) + "x" + std::to_string(d_.width) +
                           " images) at " + path_ + " but the disk has " + gib(free_bytes) +
                           " free; lower rounds, episodes_per_round or size");
      }
    }
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) throw Error(path_ + ": cannot create dataset file: " + std::strerror(errno));
    const int rc = ::posix_fallocate(fd_, 0, off_t(bytes_));
    if (rc != 0) {
      ::close(fd_);
      fd_ = -1;
      ::unlink(path_.c_str());
      throw ArgError("episodes_per_round", "the DAgger dataset needs " + gib(double(bytes_)) + " at " + path_ +
                                               " and the disk cannot hold it (" + std::strerror(rc) +
                                               "); lower rounds, episodes_per_round or size");
    }
    if (::pwrite(fd_, &want, sizeof(want), 0) != ssize_t(sizeof(want)) || ::fsync(fd_) != 0) {
      ::close(fd_);
      fd_ = -1;
      throw Error(path_ + ": cannot write the dataset header");
    }
  }
  void* p = ::mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0);
  if (p == MAP_FAILED) {
    ::close(fd_);
    fd_ = -1;
    throw Error(path_ + ": cannot map " + gib(double(bytes_)) + ": " + std::strerror(errno));
  }
  base_ = static_cast<uint8_t*>(p);
}

DaggerDataset::~DaggerDataset() {
  if (base_) ::munmap(base_, bytes_);
  if (fd_ >= 0) ::close(fd_);
}

uint8_t* DaggerDataset::image(int64_t row) const {
  return base_ + kHeaderBytes + uint64_t(row) * image_bytes(d_);
}

float* DaggerDataset::floats(int64_t row) const {
  return reinterpret_cast<float*>(base_ + kHeaderBytes + uint64_t(d_.capacity) * image_bytes(d_) +
                                  uint64_t(row) * float_bytes(d_));
}

void DaggerDataset::commit(int64_t rows) {
  if (rows < 0 || rows > d_.capacity) throw Error(path_ + ": commit of " + std::to_string(rows) + " rows");
  // The rows first, then the count that declares them valid.
  if (::msync(base_, bytes_, MS_SYNC) != 0) throw Error(path_ + ": cannot sync the dataset: " + std::strerror(errno));
  reinterpret_cast<Header*>(base_)->rows = rows;
  if (::msync(base_, kHeaderBytes, MS_SYNC) != 0) throw Error(path_ + ": cannot sync the dataset header");
}

int64_t DaggerDataset::committed() const { return reinterpret_cast<const Header*>(base_)->rows; }

// ---------------------------------------------------------------------------------------------
// The loop.

namespace {

volatile std::sig_atomic_t g_signal = 0;
void on_signal(int sig) { g_signal = sig; }

// Keys a resumption may give with other values (they do not change what is computed).
bool resumable_key(const std::string& k) {
  return k == "threads" || k == "resume" || k == "halt_at" || k == "halt_at_rows" || k == "halt_in_eval";
}

// Episode steps of the DAgger env: one env step per action, the task's time limit in env steps.
int dagger_episode_steps(const Args& a) {
  const int given = int(a.get_int("episode_steps"));
  return given > 0 ? given : envs::make_task(a.get_string("task"))->info().episode_steps * 2;
}

DaggerDataset::Dims dataset_dims(const Args& a) {
  DaggerDataset::Dims d;
  d.capacity = a.get_int("rounds") * a.get_int("episodes_per_round") * dagger_episode_steps(a);
  d.height = d.width = int(a.get_int("size"));
  d.proprio = 6;
  d.action = 4;
  return d;
}

// Random streams (counter-based: a stream per purpose and index, no state to checkpoint).
constexpr uint64_t kCoinStream = 0x434f494e00000000ull, kNoiseStream = 0x4e4f495300000000ull,
                   kShuffleStream = 0x5348554600000000ull, kEvalStream = 0x4556414c00000000ull;

class Dagger {
 public:
  explicit Dagger(const Args& args);
  int run();

 private:
  enum Phase : int32_t { Collect = 0, Train = 1, Done = 2 };
  bool collect();       // false: stopped (signal or halt)
  bool train_epochs();  // false: stopped
  bool evaluate();      // false: abandoned on a signal (redone at resume)
  int stop(const char* where);
  void save_checkpoint();
  void load_checkpoint();
  void start_round();
  // The policy's clipped Gaussian sample for n observations; counter names the noise.
  void policy_actions(float* out, const uint8_t* obs, const float* proprio, int n, uint64_t stream);
  std::string progress_line() const;
  void plot();
  bool halt_rows() const { return halt_rows_ > 0 && loop_.rows >= halt_rows_; }
  bool halt_updates() const { return halt_updates_ > 0 && loop_.updates >= halt_updates_; }

  Args args_;
  std::string dir_;
  uint64_t seed_ = 0;
  int n_ = 0, size_ = 84, steps_ = 40, rounds_ = 6, epr_ = 15, batch_ = 256, eval_every_ = 5;
  int64_t episodes_ = 200, halt_rows_ = 0, halt_updates_ = 0;
  bool halt_in_eval_ = false;
  double lr_ = 1e-3;
  std::unique_ptr<ThreadLimit> threads_;
  std::unique_ptr<envs::Batch> batch_env_;
  std::vector<envs::Distribution> dists_;
  std::vector<std::unique_ptr<envs::Batch>> eval_batches_;
  std::unique_ptr<render::Atlas> atlas_, eval_atlas_;
  std::unique_ptr<DaggerDataset> data_;
  std::unique_ptr<learn::ResNetPolicy> net_;
  std::unique_ptr<learn::ResNetPolicy::Acts> acts_;
  std::unique_ptr<CsvLog> train_csv_, eval_csv_, episodes_csv_;
  uint64_t csv_bytes_[3] = {0, 0, 0};
  Progress progress_{1.0, stderr, 60.0};
  Stopwatch clock_;
  double elapsed0_ = 0;

  // Loop state (all of it is in the checkpoint).
  struct Loop {
    int32_t phase = Collect, round = 0;
    int64_t iteration = 0;                       // collection steps of this round
    int64_t started = 0, finished = 0, won = 0;  // episodes of this round
    int64_t rows = 0, episodes = 0, updates = 0;  // totals
    int64_t epochs = 0;                           // completed epochs (all rounds)
    int64_t batch_in_epoch = 0;
    double sum_loss = 0, sum_nll = 0, sum_entropy = 0;
    int32_t eval_pending = 0;
    int64_t evals = 0;
    double elapsed = 0;
    double last_collect_success = -1, last_train_eval = -1, last_test_eval = -1, last_loss = -1;
    double epoch_seconds = 0;  // wall seconds of the epochs so far (their mean gives the ETA)
  } loop_;
  std::vector<uint8_t> recording_;  // (N) env's current episode is being recorded
  // Scratch.
  std::vector<float> expert_, actions_, mu_;
  std::vector<uint8_t> img_batch_;
  std::vector<float> prop_batch_, act_batch_;
};

// Batch proprio (EE - base (3), width (1), contacts (2)) in the authors' order: gym's Dict sorts
// its keys, so contact_flags (2), ee_grip (1), ee_pos_rel_base (3) (CUBE.md section 6).
void reorder_proprio(const float* p, float* out) {
  out[0] = p[4];
  out[1] = p[5];
  out[2] = p[3];
  out[3] = p[0];
  out[4] = p[1];
  out[5] = p[2];
}

// Atlas tile (3, H, W) -> (H, W, 3).
void to_hwc(const uint8_t* chw, uint8_t* hwc, int h, int w) {
  const size_t plane = size_t(h) * w;
  for (size_t i = 0; i < plane; ++i) {
    hwc[3 * i] = chw[i];
    hwc[3 * i + 1] = chw[plane + i];
    hwc[3 * i + 2] = chw[2 * plane + i];
  }
}

Dagger::Dagger(const Args& given) : args_(given) {
  if (!given.get_string("resume").empty()) {
    dir_ = given.get_string("resume");
    const std::string text = read_file((fs::path(dir_) / "config.txt").string());
    Args saved = train_args();
    std::vector<std::string> kept;
    for (const auto& w : split_lines(text)) {
      const std::string key = w.substr(0, w.find('='));
      if (key == "halt_at" || key == "halt_at_rows" || key == "halt_in_eval") continue;  // never inherited
      if (!(resumable_key(key) && given.given(key))) kept.push_back(w);
    }
    saved.parse(kept);
    for (const std::string key : {"threads", "halt_at", "halt_at_rows"}) {
      if (given.given(key)) saved.set(key, std::to_string(given.get_int(key)));
    }
    if (given.given("halt_in_eval")) saved.set("halt_in_eval", given.get_bool("halt_in_eval") ? "true" : "false");
    for (const std::string& line : split_lines(given.resolved())) {
      const std::string key = line.substr(0, line.find('='));
      if (given.given(key) && !resumable_key(key) && !given.same_value(saved, key)) {
        throw ArgError(key, "cannot change when resuming (the run has " + key + "=" + saved.get_string(key) + ")");
      }
    }
    saved.set("resume", dir_);
    args_ = saved;
  }
  apply_learner_defaults(args_);
  check_train_args(args_);
  const Args& a = args_;
  threads_ = std::make_unique<ThreadLimit>(int(a.get_int("threads")));
  const std::string task = a.get_string("task"), agent = a.get_string("agent");
  if (dir_.empty()) {
    dir_ = a.get_string("run_dir");
    if (dir_.empty()) dir_ = "runs/" + task + "/dagger-" + agent + "/seed" + std::to_string(a.get_int("seed"));
  }
  seed_ = uint64_t(a.get_int("seed"));
  n_ = int(a.get_int("envs"));
  size_ = int(a.get_int("size"));
  steps_ = dagger_episode_steps(a);
  rounds_ = int(a.get_int("rounds"));
  epr_ = int(a.get_int("epochs_per_round"));
  episodes_ = a.get_int("episodes_per_round");
  batch_ = int(a.get_int("batch"));
  eval_every_ = int(a.get_int("eval_every"));
  lr_ = a.get_float("lr");
  halt_updates_ = a.get_int("halt_at");
  halt_rows_ = a.get_int("halt_at_rows");
  halt_in_eval_ = a.get_bool("halt_in_eval");

  envs::BatchConfig bc;
  bc.task = task;
  bc.num_envs = n_;
  bc.seed = seed_;
  bc.action_repeat = 1;
  bc.episode_steps = steps_;
  bc.drift = a.get_float("drift");
  {
    const std::unique_ptr<envs::Task> probe = envs::make_task(task);
    dists_ = probe->eval_distributions(a.get_string("shift"));
    bc.split = dists_.front().split;
    bc.shift = dists_.front().shift;
  }
  batch_env_ = std::make_unique<envs::Batch>(bc);
  if (batch_env_->action_dim() != 4 || batch_env_->proprio_dim() != 6) {
    throw ArgError("task", "learner=dagger needs the cube suite's 4-D actions and 6-D proprioception");
  }
  const std::vector<std::string> cam_names = learn::drq_preset(agent).cameras;
  const std::vector<int> cams = {parse_cameras(batch_env_->model(), "agent", cam_names.at(0)).front()};
  render::AtlasConfig rc;
  rc.width = rc.height = size_;
  decorate_for(rc, *batch_env_);
  atlas_ = std::make_unique<render::Atlas>(batch_env_->model(), n_, cams, rc);
  const int ev = int(a.get_int("eval_episodes"));
  envs::BatchConfig ec = bc;
  ec.num_envs = ev;
  for (const envs::Distribution& dist : dists_) {
    ec.split = dist.split;
    ec.shift = dist.shift;
    ec.fixed_layouts = envs::eval_layouts(batch_env_->task(), dist.split, ev, dist.shift, seed_, 0);
    eval_batches_.push_back(std::make_unique<envs::Batch>(ec));
  }
  const int n_eval = ev * int(dists_.size());
  eval_atlas_ = std::make_unique<render::Atlas>(batch_env_->model(), n_eval, cams, rc);

  learn::ResNetPolicyConfig nc;
  nc.height = nc.width = size_;
  nc.base_width = int(a.get_int("base_width"));
  nc.feature_dim = int(a.get_int("feature_dim"));
  nc.hidden = {int(a.get_int("hidden")), int(a.get_int("hidden"))};
  // bf16 on a CPU without bf16 kernels was refused by check_train_args with one clear line.
  nc.precision = kernels::parse_precision(a.get_string("precision").c_str());
  net_ = std::make_unique<learn::ResNetPolicy>(nc);
  net_->init(seed_);
  acts_ = std::make_unique<learn::ResNetPolicy::Acts>(*net_, std::max({batch_, n_, n_eval}));

  recording_.assign(n_, 0);
  expert_.resize(size_t(std::max(n_, n_eval)) * 4);
  actions_.resize(expert_.size());
  mu_.resize(expert_.size());
  img_batch_.resize(size_t(std::max({batch_, n_, n_eval})) * size_ * size_ * 3);
  prop_batch_.resize(size_t(std::max({batch_, n_, n_eval})) * 6);
  act_batch_.resize(size_t(batch_) * 4);

  // From here on the run directory is written; a refused fresh run leaves nothing behind.
  const bool resuming = !a.get_string("resume").empty();
  const bool made_dir = !resuming && !fs::exists(dir_);
  const std::string data_path = (fs::path(dir_) / "dataset.bin").string();
  if (resuming) {
    load_checkpoint();  // first: the row count the dataset must hold
    data_ = std::make_unique<DaggerDataset>(data_path, dataset_dims(a), true, loop_.rows);
  } else {
    try {
      fs::create_directories(dir_);
      const DaggerDataset::Dims dd = dataset_dims(a);
      data_ = std::make_unique<DaggerDataset>(data_path, dd, false);
      std::printf("dataset: %lld rows x %dx%d = %s memory-mapped in %s\n", static_cast<long long>(dd.capacity),
                  size_, size_, gib(double(DaggerDataset::file_bytes(dd))).c_str(), dir_.c_str());
    } catch (...) {
      data_.reset();
      if (made_dir) fs::remove_all(dir_);
      throw;
    }
    for (const char* f : {"train.csv", "eval.csv", "eval_episodes.csv", "checkpoint.bin", "summary.txt"}) {
      fs::remove(fs::path(dir_) / f);
    }
    write_file_atomic((fs::path(dir_) / "config.txt").string(), args_.resolved());
    std::string names;
    for (const envs::Distribution& dist : dists_) names += distribution_line(dist) + "\n";
    write_file_atomic((fs::path(dir_) / "distributions.txt").string(), names);
    start_round();
  }
  train_csv_ = std::make_unique<CsvLog>((fs::path(dir_) / "train.csv").string(),
                                        std::vector<std::string>{"epoch", "round", "loss", "nll", "entropy",
                                                                 "samples", "time"});
  eval_csv_ = std::make_unique<CsvLog>((fs::path(dir_) / "eval.csv").string(),
                                       std::vector<std::string>{"frame", "step", "episode", "train_success",
                                                                "test_success", "train_reward", "test_reward"});
  episodes_csv_ = std::make_unique<CsvLog>(
      (fs::path(dir_) / "eval_episodes.csv").string(),
      std::vector<std::string>{"frame", "split", "layout", "success", "reward", "first_success_step", "distribution"});
  if (resuming) {
    train_csv_->truncate(csv_bytes_[0]);
    eval_csv_->truncate(csv_bytes_[1]);
    episodes_csv_->truncate(csv_bytes_[2]);
  }
  elapsed0_ = loop_.elapsed;
}

// A round starts with every env at a fresh episode; the first min(N, episodes) are recorded.
void Dagger::start_round() {
  batch_env_->reset_all();
  loop_.iteration = 0;
  loop_.started = std::min<int64_t>(n_, episodes_);
  loop_.finished = loop_.won = 0;
  for (int e = 0; e < n_; ++e) recording_[e] = e < loop_.started;
}

void Dagger::policy_actions(float* out, const uint8_t* obs, const float* proprio, int n, uint64_t stream) {
  const float* mu = net_->forward(*acts_, obs, proprio, n, false);
  const float* log_std = net_->params().param(net_->log_std());
  for (int e = 0; e < n; ++e) {
    Rng rng(seed_, stream + uint64_t(e));
    for (int j = 0; j < 4; ++j) {
      const float v = mu[e * 4 + j] + std::exp(log_std[j]) * rng.normal();
      out[e * 4 + j] = std::clamp(v, -1.f, 1.f);
    }
  }
}

bool Dagger::collect() {
  const double beta = std::min(1.0, std::max(0.0, double(rounds_ - loop_.round) / rounds_));
  const size_t tile = size_t(3) * size_ * size_;
  while (loop_.finished < episodes_) {
    if (g_signal != 0 || halt_rows()) return false;
    atlas_->draw(batch_env_->data());
    batch_env_->expert_actions(expert_.data());
    std::copy(expert_.begin(), expert_.begin() + size_t(n_) * 4, actions_.begin());
    // Which recorded envs act with the policy this step (U(0,1) > beta, the authors' test).
    const uint64_t tag = (uint64_t(loop_.round) << 40) + (uint64_t(loop_.iteration) << 12);
    std::vector<uint8_t> use_policy(n_, 0);
    bool any = false;
    for (int e = 0; e < n_; ++e) {
      if (!recording_[e]) continue;
      Rng coin(seed_, kCoinStream + tag + uint64_t(e));
      use_policy[e] = coin.uniform_double() > beta;
      any = any || use_policy[e];
    }
    for (int e = 0; e < n_; ++e) {
      to_hwc(atlas_->obs() + e * tile, img_batch_.data() + e * tile, size_, size_);
      reorder_proprio(batch_env_->proprio() + e * 6, prop_batch_.data() + e * 6);
    }
    if (any) {
      policy_actions(mu_.data(), img_batch_.data(), prop_batch_.data(), n_, kNoiseStream + tag);
      for (int e = 0; e < n_; ++e) {
        if (use_policy[e]) std::copy(mu_.begin() + e * 4, mu_.begin() + e * 4 + 4, actions_.begin() + e * 4);
      }
    }
    // Every visited state of a recorded episode, labelled with the clean expert action.
    for (int e = 0; e < n_; ++e) {
      if (!recording_[e]) continue;
      if (loop_.rows >= data_->dims().capacity) {
        throw Error("DAgger dataset overflow (a bug: rows are bounded by the episodes' length)");
      }
      std::memcpy(data_->image(loop_.rows), img_batch_.data() + e * tile, tile);
      float* f = data_->floats(loop_.rows);
      std::memcpy(f, prop_batch_.data() + e * 6, sizeof(float) * 6);
      std::memcpy(f + 6, expert_.data() + e * 4, sizeof(float) * 4);
      loop_.rows += 1;
    }
    batch_env_->step(actions_.data());
    loop_.iteration += 1;
    for (int e = 0; e < n_; ++e) {
      if (recording_[e] && batch_env_->done()[e]) {
        recording_[e] = 0;
        loop_.finished += 1;
        loop_.episodes += 1;
        loop_.won += batch_env_->episode_success()[e];
      } else if (!recording_[e] && batch_env_->first()[e] && loop_.started < episodes_) {
        recording_[e] = 1;
        loop_.started += 1;
      }
    }
    loop_.elapsed = elapsed0_ + clock_.seconds();
    progress_.update(progress_line());
  }
  loop_.last_collect_success = double(loop_.won) / double(episodes_);
  return true;
}

bool Dagger::train_epochs() {
  const int64_t rows = loop_.rows;
  const int64_t nb = rows / batch_;  // drop_last
  const size_t tile = size_t(3) * size_ * size_;
  while (loop_.epochs < int64_t(loop_.round + 1) * epr_) {
    if (loop_.eval_pending) {
      if (!evaluate()) return false;
      loop_.eval_pending = 0;
      save_checkpoint();
    }
    Stopwatch epoch_clock;
    // The epoch's permutation (Fisher-Yates), the same when a resumed run recomputes it.
    std::vector<int64_t> perm(static_cast<size_t>(rows));
    for (int64_t i = 0; i < rows; ++i) perm[size_t(i)] = i;
    Rng shuffle(seed_, kShuffleStream + uint64_t(loop_.epochs));
    for (int64_t i = rows - 1; i > 0; --i) {
      const int64_t j = int64_t(shuffle.uniform_double() * double(i + 1));
      std::swap(perm[size_t(i)], perm[size_t(std::min(j, i))]);
    }
    while (loop_.batch_in_epoch < nb) {
      if (g_signal != 0 || halt_updates()) return false;
      for (int b = 0; b < batch_; ++b) {
        const int64_t r = perm[size_t(loop_.batch_in_epoch * batch_ + b)];
        std::memcpy(img_batch_.data() + b * tile, data_->image(r), tile);
        const float* f = data_->floats(r);
        std::memcpy(prop_batch_.data() + b * 6, f, sizeof(float) * 6);
        std::memcpy(act_batch_.data() + b * 4, f + 6, sizeof(float) * 4);
      }
      net_->params().zero_grad();
      net_->forward(*acts_, img_batch_.data(), prop_batch_.data(), batch_, true);
      const learn::ResNetPolicy::Loss l = net_->backward(*acts_, act_batch_.data());
      net_->params().adam_step(kernels::AdamConfig{.lr = lr_});
      loop_.sum_loss += l.loss;
      loop_.sum_nll += l.nll;
      loop_.sum_entropy += l.entropy;
      loop_.batch_in_epoch += 1;
      loop_.updates += 1;
      loop_.elapsed = elapsed0_ + clock_.seconds();
      progress_.update(progress_line());
    }
    const double k = std::max<double>(1, double(nb));
    loop_.last_loss = nb > 0 ? loop_.sum_loss / k : -1;
    loop_.epochs += 1;
    loop_.epoch_seconds += epoch_clock.seconds();
    loop_.elapsed = elapsed0_ + clock_.seconds();
    train_csv_->row({double(loop_.epochs), double(loop_.round), loop_.sum_loss / k, loop_.sum_nll / k,
                     loop_.sum_entropy / k, double(rows), loop_.elapsed});
    loop_.batch_in_epoch = 0;
    loop_.sum_loss = loop_.sum_nll = loop_.sum_entropy = 0;
    if (eval_every_ > 0 ? loop_.epochs % eval_every_ == 0 : loop_.epochs == int64_t(rounds_) * epr_) {
      loop_.eval_pending = 1;
    }
    save_checkpoint();
  }
  if (loop_.eval_pending) {
    if (!evaluate()) return false;
    loop_.eval_pending = 0;
  }
  return true;
}

// eval_episodes fresh layouts per distribution (keyed by seed and evaluation count), one episode
// each, stochastic actions. A stop signal (or halt_in_eval) abandons it before anything is
// written; it is redone at resume with the same results (it depends only on the parameters, the
// epoch and the evaluation count).
bool Dagger::evaluate() {
  const int ev = eval_batches_.front()->size();
  const int nd = int(eval_batches_.size()), ne = nd * ev;
  std::vector<mjData*> datas;
  for (int k = 0; k < nd; ++k) {
    envs::Batch& b = *eval_batches_[k];
    // Fresh episodes per evaluation for the cube suite, keyed by (seed, evaluation index).
    if (b.task().fresh_eval()) {
      b.set_fixed_layouts(envs::eval_layouts(b.task(), dists_[k].split, ev, dists_[k].shift, seed_, loop_.evals));
    }
    b.reset_all();
    datas.insert(datas.end(), b.data(), b.data() + ev);
  }
  const size_t tile = size_t(3) * size_ * size_;
  EvalTally tally(dists_, ev);
  for (int t = 0; t < steps_; ++t) {
    if (g_signal != 0 || (halt_in_eval_ && t == steps_ / 2)) return false;
    eval_atlas_->draw(datas.data());
    for (int e = 0; e < ne; ++e) {
      to_hwc(eval_atlas_->obs() + e * tile, img_batch_.data() + e * tile, size_, size_);
      reorder_proprio(eval_batches_[e / ev]->proprio() + (e % ev) * 6, prop_batch_.data() + e * 6);
    }
    policy_actions(actions_.data(), img_batch_.data(), prop_batch_.data(), ne,
                   kEvalStream + (uint64_t(loop_.epochs) << 20) + (uint64_t(t) << 10));
    for (int k = 0; k < nd; ++k) eval_batches_[k]->step(actions_.data() + size_t(k) * ev * 4);
    tally.step(eval_batches_, t);
  }
  const EvalTally::Rates r = tally.finish(double(loop_.epochs), *episodes_csv_);
  loop_.last_train_eval = r.train_success;
  loop_.last_test_eval = nd > 1 ? r.test_success : -1;
  loop_.evals += 1;
  eval_csv_->row({double(loop_.epochs), double(loop_.rows), double(loop_.episodes), r.train_success, r.test_success,
                  r.train_reward, r.test_reward});
  plot();
  progress_.update(progress_line(), true);
  return true;
}

void Dagger::plot() {
  const auto ev = read_csv_columns((fs::path(dir_) / "eval.csv").string());
  std::vector<PlotSeries> series;
  series.push_back({"eval train", ev.at("frame"), ev.at("train_success"), palette_colour(0)});
  series.push_back({"eval test", ev.at("frame"), ev.at("test_success"), palette_colour(1)});
  PlotSpec spec;
  spec.title = args_.get_string("task") + " DAgger " + args_.get_string("agent") + " seed " +
               std::to_string(args_.get_int("seed"));
  spec.x_label = "epochs";
  spec.y_label = "success";
  spec.y_percent = true;
  write_line_plot((fs::path(dir_) / "learning_curves.png").string(), spec, series);
}

std::string Dagger::progress_line() const {
  auto pct = [](double v) { return v < 0 ? std::string("-") : std::to_string(int(100 * v + 0.5)) + "%"; };
  const int64_t total_epochs = int64_t(rounds_) * epr_;
  const int shown_round = std::min(loop_.round + 1, rounds_);
  char buf[320];
  std::string what;
  if (loop_.phase == Collect) {
    std::snprintf(buf, sizeof(buf), "round %d/%d collecting: episodes %lld/%lld, rows %s", shown_round, rounds_,
                  static_cast<long long>(loop_.finished), static_cast<long long>(episodes_),
                  format_count(double(loop_.rows)).c_str());
  } else {
    std::snprintf(buf, sizeof(buf), "round %d/%d training: epoch %lld/%lld, %s samples, loss %.3f", shown_round,
                  rounds_, static_cast<long long>(loop_.epochs), static_cast<long long>(total_epochs),
                  format_count(double(loop_.rows)).c_str(), loop_.last_loss);
  }
  what = buf;
  const double rate = loop_.elapsed > 0 ? double(loop_.updates) * batch_ / loop_.elapsed : 0;
  // ETA: the remaining epochs at the mean wall time per epoch so far, collections and
  // evaluations included (later rounds' epochs are longer: a lower bound until the last round).
  std::string eta = "ETA ?";
  if (loop_.epochs > 0) {
    eta = "ETA >" + format_duration(loop_.elapsed / double(loop_.epochs) * double(total_epochs - loop_.epochs));
  }
  std::snprintf(buf, sizeof(buf), " | %.0f samples/s | collect success %s | eval train %s test %s | %s", rate,
                pct(loop_.last_collect_success).c_str(), pct(loop_.last_train_eval).c_str(),
                pct(loop_.last_test_eval).c_str(), eta.c_str());
  return what + buf;
}

int Dagger::stop(const char* where) {
  progress_.finish();
  save_checkpoint();
  std::printf("stopped at epoch %lld, %lld rows%s: checkpoint written, resume with hands train resume=%s\n",
              static_cast<long long>(loop_.epochs), static_cast<long long>(loop_.rows), where, dir_.c_str());
  return 128 + (g_signal != 0 ? int(g_signal) : SIGTERM);
}

int Dagger::run() {
  std::printf("hands train: %s, dagger agent %s, seed %lld, %d envs, %d rounds x %lld episodes, %d epochs per "
              "round -> %s\n",
              args_.get_string("task").c_str(), args_.get_string("agent").c_str(),
              static_cast<long long>(seed_), n_, rounds_, static_cast<long long>(episodes_), epr_, dir_.c_str());
  std::fflush(stdout);
  while (loop_.phase != Done) {
    if (loop_.phase == Collect) {
      if (!collect()) return stop(" (collecting)");
      data_->commit(loop_.rows);
      loop_.phase = Train;
      save_checkpoint();
    }
    if (!train_epochs()) return stop(loop_.eval_pending ? " (in an evaluation)" : " (training)");
    loop_.round += 1;
    if (loop_.round >= rounds_) {
      loop_.phase = Done;
    } else {
      loop_.phase = Collect;
      start_round();
    }
    save_checkpoint();
  }
  progress_.update(progress_line(), true);
  progress_.finish();
  loop_.elapsed = elapsed0_ + clock_.seconds();
  save_checkpoint();
  const std::string summary =
      "frames=" + std::to_string(loop_.epochs) + "\nepochs=" + std::to_string(loop_.epochs) +
      "\nrows=" + std::to_string(loop_.rows) + "\nupdates=" + std::to_string(loop_.updates) +
      "\nepisodes=" + std::to_string(loop_.episodes) + "\neval_train_success=" + std::to_string(loop_.last_train_eval) +
      "\neval_test_success=" + std::to_string(loop_.last_test_eval) + "\nwall_seconds=" + std::to_string(loop_.elapsed) +
      "\nepoch_seconds=" + std::to_string(loop_.epoch_seconds) + "\n";
  write_file_atomic((fs::path(dir_) / "summary.txt").string(), summary);
  std::printf("done: %s", summary.c_str());
  return 0;
}

void Dagger::save_checkpoint() {
  // The dataset's rows are synced and counted before the checkpoint that refers to them, and so
  // are the logs' rows.
  data_->commit(loop_.rows);
  for (CsvLog* log : {train_csv_.get(), eval_csv_.get(), episodes_csv_.get()}) {
    if (log) log->sync();
  }
  CheckpointFile ck;
  ck.set("config", args_.resolved());
  {
    ByteWriter w;
    w.put(loop_);
    w.put_vector(recording_);
    w.put<uint64_t>(train_csv_ ? train_csv_->bytes() : 0);
    w.put<uint64_t>(eval_csv_ ? eval_csv_->bytes() : 0);
    w.put<uint64_t>(episodes_csv_ ? episodes_csv_->bytes() : 0);
    ck.set("loop", std::move(w.bytes()));
  }
  {
    ByteWriter w;
    batch_env_->save(w);
    ck.set("batch", std::move(w.bytes()));
  }
  {
    ByteWriter w;
    learn::ParamStore& ps = net_->params();
    w.put<int64_t>(ps.step());
    w.put_array(ps.params(), ps.size());
    w.put_array(ps.adam_m(), ps.size());
    w.put_array(ps.adam_v(), ps.size());
    w.put_vector(net_->running());
    ck.set("policy", std::move(w.bytes()));
  }
  ck.write((fs::path(dir_) / "checkpoint.bin").string());
}

void Dagger::load_checkpoint() {
  const std::string path = (fs::path(dir_) / "checkpoint.bin").string();
  const CheckpointFile ck = CheckpointFile::read(path);
  {
    ByteReader r(ck.get("loop"), path + " [loop]");
    loop_ = r.get<Loop>();
    r.get_array(recording_.data(), recording_.size());
    for (uint64_t& b : csv_bytes_) b = r.get<uint64_t>();
    if (!r.done()) throw Error(path + ": loop section has extra data (another learner?)");
  }
  {
    ByteReader r(ck.get("batch"), path + " [batch]");
    batch_env_->load(r);
  }
  {
    ByteReader r(ck.get("policy"), path + " [policy]");
    learn::ParamStore& ps = net_->params();
    ps.set_step(r.get<int64_t>());
    r.get_array(ps.params(), ps.size());
    r.get_array(ps.adam_m(), ps.size());
    r.get_array(ps.adam_v(), ps.size());
    r.get_array(net_->running().data(), net_->running().size());
    if (!r.done()) throw Error(path + ": policy section has extra data (another network size?)");
  }
  std::printf("resumed %s at round %d, epoch %lld, %lld rows\n", dir_.c_str(), loop_.round + 1,
              static_cast<long long>(loop_.epochs), static_cast<long long>(loop_.rows));
}

}  // namespace

uint64_t dagger_dataset_bytes(const Args& args) {
  Args a = args;
  apply_learner_defaults(a);
  return DaggerDataset::file_bytes(dataset_dims(a));
}

uint64_t dagger_memory_bytes(const Args& args) {
  Args a = args;
  apply_learner_defaults(a);
  // The ResNet's activations (ResNetPolicy::Acts: conv output and BN output per conv, four
  // gradient maps of the largest size) at max(batch, the evaluation batch), plus the dataset.
  const int64_t s = a.get_int("size"), w = a.get_int("base_width");
  auto half = [](int64_t x) { return (x + 1) / 2; };
  const int64_t m1 = half(s), m2 = half(m1), m3 = half(m2), m4 = half(m3), m5 = half(m4);
  const int64_t maps = m1 * m1 * w + 4 * m2 * m2 * w + 5 * m3 * m3 * 2 * w + 5 * m4 * m4 * 4 * w + 5 * m5 * m5 * 8 * w;
  const int64_t biggest = std::max(m1 * m1 * w, s * s * 3);
  const int64_t per_sample = 2 * maps + 4 * biggest + 2 * m2 * m2 * w;
  const int64_t dists = int64_t(envs::make_task(a.get_string("task"))->eval_distributions(a.get_string("shift")).size());
  const int64_t batch = std::max(a.get_int("batch"), a.get_int("eval_episodes") * dists);
  const uint64_t params = uint64_t(4 * 4) * 12000000ull * uint64_t(w * w) / 4096;  // p, g, m, v at 11.2M for w = 64
  return DaggerDataset::file_bytes(dataset_dims(a)) + uint64_t(per_sample * batch) * sizeof(float) + params;
}

int train_dagger(const Args& args) {
  g_signal = 0;
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGUSR1, on_signal);
  Dagger d(args);
  return d.run();
}

}  // namespace hands::tools
