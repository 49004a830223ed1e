#include "learn/replay/demos.hpp"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/checkpoint.hpp"
#include "core/error.hpp"
#include "core/files.hpp"

namespace hands::learn {

namespace {

constexpr char kMagic[8] = {'H', 'A', 'N', 'D', 'S', 'D', 'M', 'O'};
constexpr size_t kPrefix = sizeof(kMagic) + sizeof(uint32_t) + sizeof(uint64_t);

size_t sz(int64_t v) { return static_cast<size_t>(v); }

}  // namespace

int64_t Demos::transitions() const {
  int64_t n = 0;
  for (int32_t l : lengths) n += l;
  return n;
}

int64_t Demos::terminal_episodes() const {
  int64_t n = 0;
  for (uint8_t t : terminal) n += t ? 1 : 0;
  return n;
}

void Demos::add_episode(const uint8_t* obs, const float* acts, int steps, bool terminal_, bool success_) {
  if (steps < 1) throw Error("demos: an episode needs at least one action");
  const size_t step_bytes = sz(num_cameras()) * frame_bytes();
  frames.insert(frames.end(), obs, obs + (sz(steps) + 1) * step_bytes);
  actions.insert(actions.end(), acts, acts + sz(steps) * sz(action_dim));
  lengths.push_back(steps);
  terminal.push_back(terminal_ ? 1 : 0);
  success.push_back(success_ ? 1 : 0);
  index();
}

void Demos::index() {
  step_offset.assign(lengths.size(), 0);
  action_offset.assign(lengths.size(), 0);
  int64_t s = 0, a = 0;
  for (size_t e = 0; e < lengths.size(); ++e) {
    step_offset[e] = s;
    action_offset[e] = a;
    s += lengths[e] + 1;
    a += lengths[e];
  }
}

const uint8_t* Demos::frame(int ep, int t, int cam) const {
  const size_t step = sz(step_offset[sz(ep)] + t);
  return frames.data() + (step * sz(num_cameras()) + sz(cam)) * frame_bytes();
}

const uint8_t* Demos::stack_frame(int ep, int t, int cam, int k) const {
  return frame(ep, std::max(0, t - (frame_stack - 1 - k)), cam);
}

const float* Demos::action(int ep, int t) const {
  return actions.data() + sz(action_offset[sz(ep)] + t) * sz(action_dim);
}

int Demos::camera_index(const std::string& name) const {
  for (int c = 0; c < num_cameras(); ++c) {
    if (cameras[sz(c)] == name) return c;
  }
  return -1;
}

void save_demos(const std::string& path, const Demos& d) {
  if (d.episodes() == 0) throw Error(path + ": no demonstration episodes to write");
  ByteWriter w;
  w.put_string(d.task);
  w.put_string(d.shift);
  w.put<uint64_t>(d.cameras.size());
  for (const std::string& c : d.cameras) w.put_string(c);
  for (int v : {d.height, d.width, d.frame_stack, d.action_dim, d.action_repeat}) w.put<int32_t>(v);
  w.put<double>(d.noise);
  w.put<uint64_t>(d.seed);
  w.put<int64_t>(d.episodes());
  w.put<int64_t>(d.transitions());
  w.put_vector(d.lengths);
  w.put_vector(d.terminal);
  w.put_vector(d.success);
  w.put_vector(d.frames);
  w.put_vector(d.actions);
  const std::string& payload = w.bytes();
  std::string file;
  file.reserve(kPrefix + payload.size() + 4);
  file.append(kMagic, sizeof(kMagic));
  const uint32_t version = kDemosVersion;
  const uint64_t n = payload.size();
  const uint32_t crc = crc32(payload.data(), payload.size());
  file.append(reinterpret_cast<const char*>(&version), sizeof(version));
  file.append(reinterpret_cast<const char*>(&n), sizeof(n));
  file.append(payload);
  file.append(reinterpret_cast<const char*>(&crc), sizeof(crc));
  write_file_atomic(path, file);
}

Demos load_demos(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) throw Error(path + ": no such demonstrations file");
  const std::string file = read_file(path);
  if (file.size() < sizeof(kMagic) || std::memcmp(file.data(), kMagic, sizeof(kMagic)) != 0) {
    throw Error(path + ": not a demonstrations file (bad magic; `hands demos` writes them)");
  }
  if (file.size() < kPrefix) throw Error(path + ": truncated (the header is incomplete)");
  uint32_t version = 0;
  uint64_t n = 0;
  std::memcpy(&version, file.data() + sizeof(kMagic), sizeof(version));
  std::memcpy(&n, file.data() + sizeof(kMagic) + sizeof(version), sizeof(n));
  if (version != kDemosVersion) {
    throw Error(path + ": demonstrations file version " + std::to_string(version) + ", this build reads " +
                std::to_string(kDemosVersion) + " (record them again with `hands demos`)");
  }
  if (file.size() - kPrefix < n + 4) {
    throw Error(path + ": truncated (" + std::to_string(file.size()) + " bytes, the header promises " +
                std::to_string(kPrefix + n + 4) + ")");
  }
  if (file.size() - kPrefix > n + 4) {
    throw Error(path + ": " + std::to_string(file.size() - kPrefix - n - 4) + " bytes after the checksum");
  }
  uint32_t crc = 0;
  std::memcpy(&crc, file.data() + kPrefix + n, sizeof(crc));
  const std::string_view payload(file.data() + kPrefix, n);
  if (crc32(payload.data(), payload.size()) != crc) {
    throw Error(path + ": checksum mismatch (the file is corrupt)");
  }
  Demos d;
  ByteReader r(payload, path);
  d.task = r.get_string();
  d.shift = r.get_string();
  const uint64_t ncam = r.get<uint64_t>();
  if (ncam > 16) throw Error(path + ": " + std::to_string(ncam) + " cameras (corrupt header)");
  for (uint64_t c = 0; c < ncam; ++c) d.cameras.push_back(r.get_string());
  int* dims[5] = {&d.height, &d.width, &d.frame_stack, &d.action_dim, &d.action_repeat};
  for (int* v : dims) *v = r.get<int32_t>();
  d.noise = r.get<double>();
  d.seed = r.get<uint64_t>();
  const int64_t episodes = r.get<int64_t>(), steps = r.get<int64_t>();
  d.lengths = r.get_vector<int32_t>();
  d.terminal = r.get_vector<uint8_t>();
  d.success = r.get_vector<uint8_t>();
  d.frames = r.get_vector<uint8_t>();
  d.actions = r.get_vector<float>();
  if (!r.done()) throw Error(path + ": extra data after the actions");
  auto bad = [&](const std::string& what) { return Error(path + ": inconsistent file: " + what); };
  if (d.height < 1 || d.width < 1 || d.frame_stack < 1 || d.action_dim < 1 || d.action_repeat < 1) {
    throw bad("non-positive image size, frame stack, action dim or action repeat");
  }
  if (ncam == 0) throw bad("no cameras");
  if (episodes < 1 || int64_t(d.lengths.size()) != episodes || int64_t(d.terminal.size()) != episodes ||
      int64_t(d.success.size()) != episodes) {
    throw bad("the episode count disagrees with the per-episode arrays");
  }
  for (int32_t l : d.lengths) {
    if (l < 1) throw bad("an episode without actions");
  }
  if (d.transitions() != steps) throw bad("the step count disagrees with the episode lengths");
  if (d.frames.size() != sz(steps + episodes) * sz(d.num_cameras()) * d.frame_bytes()) {
    throw bad("the frames do not match (steps + episodes) x cameras x 3 x H x W");
  }
  if (d.actions.size() != sz(steps) * sz(d.action_dim)) throw bad("the actions do not match steps x action dim");
  d.index();
  return d;
}

void check_demos(const Demos& d, const std::string& path, const std::string& task,
                 const std::vector<std::string>& cameras, int height, int width, int frame_stack,
                 int action_dim, int action_repeat) {
  const std::string at = path + " ";
  if (d.task != task) throw ArgError("demos", at + "holds " + d.task + " demonstrations, the run's task is " + task);
  for (const std::string& c : cameras) {
    if (d.camera_index(c) < 0) {
      std::string have;
      for (const std::string& h : d.cameras) have += (have.empty() ? "" : ",") + h;
      throw ArgError("demos", at + "has no camera '" + c + "' (it holds " + have + ")");
    }
  }
  if (d.height != height || d.width != width) {
    throw ArgError("demos", at + "holds " + std::to_string(d.height) + "x" + std::to_string(d.width) +
                                " images, the run's size is " + std::to_string(height) + "x" + std::to_string(width));
  }
  if (d.frame_stack != frame_stack) {
    throw ArgError("demos", at + "was recorded for frame stack " + std::to_string(d.frame_stack) +
                                ", the run stacks " + std::to_string(frame_stack));
  }
  if (d.action_dim != action_dim) {
    throw ArgError("demos", at + "has " + std::to_string(d.action_dim) + "-d actions, the task's are " +
                                std::to_string(action_dim) + "-d");
  }
  if (d.action_repeat != action_repeat) {
    throw ArgError("demos", at + "was recorded at action repeat " + std::to_string(d.action_repeat) +
                                ", the run acts at " + std::to_string(action_repeat));
  }
  if (d.transitions() < 1) throw ArgError("demos", at + "holds no transitions");
}

Demos random_demos(Rng& rng, const std::vector<std::string>& cameras, int episodes, int max_len,
                   int height, int width, int action_dim) {
  Demos d;
  d.task = "cube-grasp";
  d.shift = "train";
  d.cameras = cameras;
  d.height = height;
  d.width = width;
  d.action_dim = action_dim;
  for (int e = 0; e < episodes; ++e) {
    const int len = 1 + (e * 7) % std::max(1, max_len);
    std::vector<uint8_t> obs((sz(len) + 1) * sz(d.num_cameras()) * d.frame_bytes());
    for (auto& v : obs) v = static_cast<uint8_t>(rng.next_u32() & 0xff);
    std::vector<float> acts(sz(len) * sz(action_dim));
    for (auto& v : acts) v = 2.f * rng.uniform() - 1.f;
    d.add_episode(obs.data(), acts.data(), len, e % 2 == 0, e % 2 == 0);
  }
  return d;
}

}  // namespace hands::learn
