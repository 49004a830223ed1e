#include "learn/replay/replay.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "core/error.hpp"

namespace hands::learn {

namespace {

constexpr uint64_t kMagic = 0x59414c5045524448ull;  // "HDREPLAY"
constexpr uint32_t kVersion = 3;  // 2: a terminal flag per step; 3: slack slots, a seq per slot
constexpr size_t kHeaderBytes = 4096;
constexpr size_t kAlign = 64;

size_t align_up(size_t n) { return (n + kAlign - 1) / kAlign * kAlign; }

// The file's first page: what the rings were laid out for.
struct Header {
  uint64_t magic;
  uint32_t version, num_envs;
  int64_t ring;
  int32_t cameras, height, width, proprio_dim, action_dim;
  int64_t slack;
};

std::string gib(double bytes) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f GiB", bytes / (1024.0 * 1024.0 * 1024.0));
  return buf;
}

int64_t ring_of(const ReplayConfig& c) { return (c.capacity + c.num_envs - 1) / c.num_envs; }

size_t meta_bytes(const ReplayConfig& c) {
  return align_up(24 + sizeof(float) * static_cast<size_t>(c.proprio_dim + c.action_dim));
}

size_t slot_bytes_of(const ReplayConfig& c) {
  return meta_bytes(c) + align_up(static_cast<size_t>(c.cameras) * 3 * c.height * c.width);
}

}  // namespace

// The fixed part of a time step; proprio (P) and action (A) floats follow it, then the frames.
struct Replay::Step {
  int64_t seq;            // the step this slot holds (written first: see add())
  int64_t episode_first;  // seq of the episode's first step
  float reward;           // reward that followed this step's action
  uint8_t has_action;
  uint8_t terminal;       // this observation ended its episode (the task's termination)
  uint16_t pad;
};

uint64_t Replay::file_bytes(const ReplayConfig& c) {
  static_assert(sizeof(Step) == 24, "meta_bytes() counts 24 bytes before the floats");
  return kHeaderBytes + static_cast<uint64_t>(c.num_envs) * static_cast<uint64_t>(ring_of(c) + c.slack) *
                            slot_bytes_of(c);
}

Replay::Replay(const ReplayConfig& config, const std::string& path, bool reopen)
    : config_(config), path_(path) {
  if (config_.capacity < 1) throw ArgError("replay_capacity", "must be positive");
  if (config_.num_envs < 1 || config_.frame_stack < 1 || config_.nstep < 1) {
    throw Error("replay: bad configuration");
  }
  if (config_.slack < 0) throw Error("replay: negative slack");
  ring_ = ring_of(config_);
  if (ring_ < config_.nstep + config_.frame_stack + 1) {
    throw ArgError("replay_capacity", "too small for " + std::to_string(config_.num_envs) +
                                          " envs (each ring needs more than n-step + stack)");
  }
  frame_bytes_ = static_cast<size_t>(3) * config_.height * config_.width;
  slot_bytes_ = slot_bytes_of(config_);
  bootstrap_ = std::pow(config_.discount, static_cast<float>(config_.nstep));
  written_.assign(config_.num_envs, 0);
  episode_start_.assign(config_.num_envs, -1);

  const bool exists = std::filesystem::exists(path_);
  if (reopen && !exists) throw Error(path_ + ": replay file to resume from is missing");
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error(path_ + ": cannot open replay file: " + std::strerror(errno));
  Header want{};  // zeroed, padding included: the header is compared byte for byte
  want.magic = kMagic;
  want.version = kVersion;
  want.num_envs = static_cast<uint32_t>(config_.num_envs);
  want.ring = ring_;
  want.cameras = config_.cameras;
  want.height = config_.height;
  want.width = config_.width;
  want.proprio_dim = config_.proprio_dim;
  want.action_dim = config_.action_dim;
  want.slack = config_.slack;
  if (reopen) {
    struct stat st {};
    Header have{};
    const bool read = ::pread(fd_, &have, sizeof(have), 0) == static_cast<ssize_t>(sizeof(have));
    // The file's slack wins: it is how the file was laid out, and it only adds slots.
    if (read && have.magic == kMagic && have.version == kVersion && have.slack >= 0) {
      config_.slack = want.slack = have.slack;
    }
    bytes_ = file_bytes(config_);
    if (!read || ::fstat(fd_, &st) != 0 || static_cast<uint64_t>(st.st_size) != bytes_ ||
        std::memcmp(&have, &want, sizeof(have)) != 0) {
      ::close(fd_);
      throw Error(path_ + ": replay file does not match this run's configuration (truncated, made "
                          "for other sizes, or by an older hands with replay format " +
                  std::to_string(have.magic == kMagic ? have.version : 0) + ", this one writes " +
                  std::to_string(kVersion) + ")");
    }
  } else {
    bytes_ = file_bytes(config_);
    if (::ftruncate(fd_, 0) != 0) throw Error(path_ + ": cannot truncate: " + std::strerror(errno));
    // Reserve every block now, so a full disk fails here with sizes instead of a SIGBUS later.
    const int rc = ::posix_fallocate(fd_, 0, static_cast<off_t>(bytes_));
    if (rc != 0) {
      ::close(fd_);
      ::unlink(path_.c_str());
      throw ArgError("replay_capacity", "the replay file needs " + gib(double(bytes_)) + " at " +
                                            path_ + " and the disk cannot hold it (" +
                                            std::strerror(rc) + "); lower replay_capacity");
    }
    if (::pwrite(fd_, &want, sizeof(want), 0) != static_cast<ssize_t>(sizeof(want))) {
      throw Error(path_ + ": cannot write replay header");
    }
  }
  void* p = ::mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0);
  if (p == MAP_FAILED) {
    ::close(fd_);
    throw Error(path_ + ": cannot map " + gib(double(bytes_)) + ": " + std::strerror(errno));
  }
  base_ = static_cast<uint8_t*>(p);
  ::madvise(base_, bytes_, MADV_RANDOM);
  slack_ = config_.slack;
  phys_ = ring_ + slack_;
}

Replay::~Replay() {
  if (base_) ::munmap(base_, bytes_);
  if (fd_ >= 0) ::close(fd_);
}

uint8_t* Replay::slot(int env, int64_t seq) const {
  const uint64_t index = static_cast<uint64_t>(env) * phys_ + static_cast<uint64_t>(seq % phys_);
  return base_ + kHeaderBytes + index * slot_bytes_;
}

Replay::Step* Replay::step(int env, int64_t seq) const {
  return reinterpret_cast<Step*>(slot(env, seq));
}

float* Replay::floats(int env, int64_t seq) const {
  return reinterpret_cast<float*>(slot(env, seq) + sizeof(Step));
}

const float* Replay::proprio(int env, int64_t seq) const { return floats(env, seq); }

const float* Replay::action(int env, int64_t seq) const {
  return proprio(env, seq) + config_.proprio_dim;
}

int64_t Replay::stack_seq(int env, int64_t seq, int k) const {
  const int64_t back = config_.frame_stack - 1 - k;
  return std::max(seq - back, step(env, seq)->episode_first);
}

const uint8_t* Replay::stack_frame(int env, int64_t seq, int cam, int k) const {
  return slot(env, stack_seq(env, seq, k)) + meta_bytes(config_) +
         static_cast<size_t>(cam) * frame_bytes_;
}

const float* Replay::stack_proprio(int env, int64_t seq, int k) const {
  return proprio(env, stack_seq(env, seq, k));
}

bool Replay::terminal(int env, int64_t seq) const { return step(env, seq)->terminal != 0; }

int64_t Replay::next_seq(int env, int64_t seq) const {
  for (int k = 1; k < config_.nstep; ++k) {
    if (step(env, seq + k)->terminal) return seq + k;
  }
  return seq + config_.nstep;
}

float Replay::nstep_reward(int env, int64_t seq) const {
  const int64_t next = next_seq(env, seq);
  float r = 0, g = 1;
  for (int64_t i = seq; i < next; ++i) {
    r += g * step(env, i)->reward;
    g *= config_.discount;
  }
  return r;
}

float Replay::discount(int env, int64_t seq) const {
  return step(env, next_seq(env, seq))->terminal ? 0.f : bootstrap_;
}

int64_t Replay::episode_first(int env, int64_t seq) const { return step(env, seq)->episode_first; }

int64_t Replay::stored_begin(int env) const { return std::max<int64_t>(0, written_[env] - ring_); }

bool Replay::sampleable(int env, int64_t seq) const {
  if (seq < stored_begin(env) || seq >= written_[env]) return false;
  const int64_t first = step(env, seq)->episode_first;
  // The n-step future within the episode, or up to a terminal observation inside it (a terminal
  // step itself has no action, so it never starts a transition: its next step is another episode).
  for (int k = 1; k <= config_.nstep; ++k) {
    const int64_t s = seq + k;
    if (s >= written_[env] || step(env, s)->episode_first != first) return false;
    if (step(env, s)->terminal) break;
  }
  return std::max(seq - (config_.frame_stack - 1), first) >= stored_begin(env);
}

int64_t Replay::size() const {
  int64_t n = 0;
  for (int e = 0; e < config_.num_envs; ++e) n += written_[e] - stored_begin(e);
  return n;
}

void Replay::add(const uint8_t* frames, const float* proprio_in, const float* prev_actions,
                 const float* rewards, const uint8_t* first, const uint8_t* terminal) {
  const int c = config_.cameras, p_dim = config_.proprio_dim, a_dim = config_.action_dim;
  for (int e = 0; e < config_.num_envs; ++e) {
    if (!first[e] && written_[e] == 0) {
      throw Error("replay: env " + std::to_string(e) + " continues an episode it never began");
    }
  }
  tbb::parallel_for(0, config_.num_envs, [&](int e) {
    const int64_t seq = written_[e];
    if (first[e]) {
      episode_start_[e] = seq;
    } else {
      Step* last = step(e, seq - 1);
      last->reward = rewards[e];
      last->has_action = 1;
      std::memcpy(floats(e, seq - 1) + p_dim, prev_actions + static_cast<size_t>(e) * a_dim,
                  sizeof(float) * a_dim);
    }
    Step* s = step(e, seq);
    // The slot's seq first, then its data: a kill -9 between the two leaves a slot that no longer
    // claims the step it held, which window_intact() sees. (Stores to the mapped file reach the
    // page cache in program order once the compiler keeps them in that order.)
    s->seq = seq;
    std::atomic_signal_fence(std::memory_order_seq_cst);
    s->episode_first = episode_start_[e];
    s->reward = 0;
    s->has_action = 0;
    s->terminal = !first[e] && terminal && terminal[e] ? 1 : 0;
    s->pad = 0;
    std::memcpy(floats(e, seq), proprio_in + static_cast<size_t>(e) * p_dim,
                sizeof(float) * p_dim);
    std::memcpy(slot(e, seq) + meta_bytes(config_), frames + static_cast<size_t>(e) * c * frame_bytes_,
                c * frame_bytes_);
    written_[e] = seq + 1;
  });
}

void Replay::sample(Rng& rng, int batch, ReplaySample* out) const {
  const int64_t total = size();
  if (total == 0) throw Error("replay: nothing to sample yet");
  for (int b = 0; b < batch; ++b) {
    for (int attempt = 0;; ++attempt) {
      if (attempt > 100000) throw Error("replay: no sampleable transition (episodes too short?)");
      // Uniform over stored steps, then reject those without a full n-step future in their
      // episode: the accepted ones are uniform over sampleable transitions.
      int64_t pick = static_cast<int64_t>(rng.uniform_double() * static_cast<double>(total));
      int env = 0;
      while (pick >= written_[env] - stored_begin(env)) {
        pick -= written_[env] - stored_begin(env);
        ++env;
      }
      const int64_t seq = stored_begin(env) + pick;
      if (sampleable(env, seq)) {
        out[b] = {env, seq};
        break;
      }
    }
  }
}

void Replay::flush() const {
  if (::msync(base_, bytes_, MS_SYNC) != 0) throw Error(path_ + ": msync failed: " + std::strerror(errno));
}

void Replay::restore(const State& s) {
  if (s.written.size() != written_.size() || s.episode_start.size() != written_.size()) {
    throw Error(path_ + ": replay cursors do not match the number of envs");
  }
  written_ = s.written;
  episode_start_ = s.episode_start;
}

bool Replay::window_intact(std::string* why) const {
  for (int e = 0; e < config_.num_envs; ++e) {
    // Steps are written in order, so the window's oldest step is the first a later write reaches
    // (seq + ring + slack lands in its slot); the newest may have had its reward and action set
    // by the step after it, which a resumed run rewrites with the same values.
    const int64_t oldest = stored_begin(e);
    if (written_[e] > 0 && step(e, oldest)->seq != oldest) {
      if (why) {
        *why = "env " + std::to_string(e) + "'s step " + std::to_string(oldest) + " was overwritten by step " +
               std::to_string(step(e, oldest)->seq) + " (written after the checkpoint; slack " +
               std::to_string(slack_) + " steps per env)";
      }
      return false;
    }
  }
  return true;
}

void fill_random(Replay& replay, Rng& rng, int steps, const std::vector<int>& env0_restarts) {
  const ReplayConfig& c = replay.config();
  const size_t n = static_cast<size_t>(c.num_envs);
  std::vector<uint8_t> frames(n * std::max(c.cameras, 1) * 3 * c.height * c.width);
  std::vector<float> p(n * c.proprio_dim), act(n * c.action_dim), rew(n);
  std::vector<uint8_t> first(n);
  for (int t = 0; t < steps; ++t) {
    for (auto& v : frames) v = static_cast<uint8_t>(rng.below(256));
    for (auto& v : p) v = rng.uniform() - 0.5f;
    for (auto& v : act) v = 2 * rng.uniform() - 1;
    for (auto& v : rew) v = 10 * rng.uniform();
    for (size_t e = 0; e < n; ++e) first[e] = t == 0;
    first[0] = t == 0 || std::find(env0_restarts.begin(), env0_restarts.end(), t) != env0_restarts.end();
    replay.add(frames.data(), p.data(), act.data(), rew.data(), first.data());
  }
}

std::string replay_budget(const ReplayConfig& c, const std::string& dir) {
  struct statvfs fs {};
  const double disk = ::statvfs(dir.c_str(), &fs) == 0 ? double(fs.f_bavail) * double(fs.f_frsize) : 0;
  const double ram = double(::sysconf(_SC_PHYS_PAGES)) * double(::sysconf(_SC_PAGESIZE));
  const double bytes = double(Replay::file_bytes(c));
  std::string s = "replay: " + std::to_string(c.capacity) + " steps x " + std::to_string(c.cameras) +
                  " cameras x " + std::to_string(c.height) + "x" + std::to_string(c.width) +
                  " = " + gib(bytes) + " memory-mapped in " + dir + " (disk free " + gib(disk) +
                  ", RAM " + gib(ram) + ")";
  if (bytes > 0.8 * ram) s += "; larger than 80% of RAM, sampling will read from disk";
  return s;
}

}  // namespace hands::learn
