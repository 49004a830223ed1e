#include "tools/sweep.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>
#include <toml++/toml.h>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/progress.hpp"
#include "core/threads.hpp"
#include "tools/train.hpp"

namespace hands::tools {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

const std::string* SweepRun::find(const std::string& key) const {
  for (const auto& v : keys) {
    if (v.key == key) return &v.value;
  }
  return nullptr;
}

namespace {

// Keys the sweep sets itself, never the file.
bool sweep_owned_key(const std::string& k) {
  return k == "run_dir" || k == "resume" || k == "halt_at" || k == "threads" || k == "seed";
}

[[noreturn]] void refuse(const std::string& file, int line, const std::string& key, const std::string& what) {
  throw ArgError(file + ":" + std::to_string(line) + ": " + key, what);
}

// A TOML scalar as the text `hands train` would get on its command line.
bool scalar_text(const toml::node& n, std::string& out) {
  if (const auto* s = n.as_string()) {
    out = s->get();
  } else if (const auto* i = n.as_integer()) {
    out = std::to_string(i->get());
  } else if (const auto* f = n.as_floating_point()) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof(buf), f->get());  // shortest round trip
    out.assign(buf, r.ptr);
  } else if (const auto* b = n.as_boolean()) {
    out = b->get() ? "true" : "false";
  } else {
    return false;
  }
  return true;
}

int line_of(const toml::node& n) { return static_cast<int>(n.source().begin.line); }
int line_of(const toml::key& k) { return static_cast<int>(k.source().begin.line); }

// A table's entries in file order (toml++ keeps them sorted by key), so that errors name the
// first offending line and "given twice" names the second occurrence.
std::vector<std::pair<const toml::key*, const toml::node*>> in_file_order(const toml::table& t) {
  std::vector<std::pair<const toml::key*, const toml::node*>> out;
  for (auto&& [k, v] : t) out.emplace_back(&k, &v);
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return line_of(*a.first) < line_of(*b.first); });
  return out;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::string(v) : fallback;
}

// The absolute path of this executable (the hands binary the launchers start again).
std::string self_exe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw Error("cannot find the hands executable (/proc/self/exe): " + ec.message());
  return p.string();
}

// Runs a command, returns its exit code and stdout+stderr (-1 if it could not start).
int run_command(const std::string& cmd, std::string& out) {
  out.clear();
  FILE* pipe = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  while (size_t n = std::fread(buf, 1, sizeof(buf), pipe)) out.append(buf, n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

void append_line(const fs::path& path, const std::string& line) {
  std::ofstream f(path, std::ios::app);
  f << line << "\n";
  f.flush();
  if (!f) throw Error("cannot append to " + path.string());
}

// The last complete line of a text file ("" if none): logs grow by whole lines, so reading the
// last few KiB is enough and stays cheap however long the run.
std::string last_line(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return "";
  f.seekg(0, std::ios::end);
  const std::streamoff size = f.tellg();
  const std::streamoff from = std::max<std::streamoff>(0, size - 8192);
  f.seekg(from);
  std::string tail(static_cast<size_t>(size - from), '\0');
  f.read(tail.data(), static_cast<std::streamsize>(tail.size()));
  if (!tail.empty() && tail.back() == '\n') tail.pop_back();
  const size_t nl = tail.rfind('\n');
  if (nl == std::string::npos) return from == 0 ? "" : tail;  // only a header (or one long line)
  return tail.substr(nl + 1);
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream is(s);
  while (std::getline(is, cur, sep)) out.push_back(cur);
  return out;
}

}  // namespace

Sweep load_sweep(const std::string& path) {
  if (!fs::is_regular_file(path)) throw ArgError("file", "no sweep file at " + path);
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    refuse(path, static_cast<int>(e.source().begin.line), "TOML", std::string(e.description()));
  }
  Sweep sw;
  sw.file = path;
  std::vector<SweepValue> fixed;
  struct Axis {
    std::string key;
    int line;
    std::vector<SweepValue> values;
  };
  std::vector<Axis> axes;
  bool have_seeds = false;
  int seeds_line = 1;
  std::set<std::string> seen;  // train keys given so far (fixed or axis)
  for (const auto& [kp, np] : in_file_order(root)) {
    const toml::key& k = *kp;
    const toml::node& node = *np;
    const std::string key(k.str());
    const int line = line_of(k);
    if (key == "name") {
      if (!node.is_string() || node.as_string()->get().empty()) refuse(path, line, key, "expected a non-empty string");
      sw.name = node.as_string()->get();
      for (char c : sw.name) {
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) {
          refuse(path, line, key, "'" + sw.name + "': use letters, digits, '-', '_' and '.' only (it names a directory)");
        }
      }
    } else if (key == "seeds") {
      const toml::array* arr = node.as_array();
      if (!arr) refuse(path, line, key, "expected a list of seeds, e.g. seeds = [1, 2, 3]");
      if (arr->empty()) refuse(path, line, key, "empty list: a sweep needs at least one seed");
      std::set<std::string> distinct;
      for (const toml::node& el : *arr) {
        std::string v;
        if (!el.is_integer() || !scalar_text(el, v)) refuse(path, line_of(el), key, "expected integer seeds");
        Args probe = train_args();
        try {
          probe.set("seed", v);
        } catch (const ArgError& e) {
          refuse(path, line_of(el), key, std::string(e.what()).substr(6));
        }
        if (!distinct.insert(v).second) refuse(path, line_of(el), key, "seed " + v + " is listed twice");
        sw.seeds.push_back(v);
      }
      have_seeds = true;
      seeds_line = line;
    } else if (key == "train" || key == "grid" || key == "launch") {
      const toml::table* tbl = node.as_table();
      if (!tbl) refuse(path, line, key, "expected a table [" + key + "]");
      for (const auto& [k2p, v2p] : in_file_order(*tbl)) {
        const toml::key& k2 = *k2p;
        const toml::node& v2 = *v2p;
        const std::string tk(k2.str());
        const int tline = line_of(k2);
        if (key == "launch") {
          std::string v;
          if (!scalar_text(v2, v)) refuse(path, tline, tk, "expected a single value");
          sw.launch.push_back({tk, v, tline});
          continue;
        }
        if (sweep_owned_key(tk)) {
          refuse(path, tline, tk,
                 tk == "seed" ? "set by the sweep: list the seeds as seeds = [...]"
                              : "set by the sweep for each run, not by the sweep file");
        }
        Args probe = train_args();
        try {
          probe.get_string(tk);  // unknown key -> ArgError
        } catch (const ArgError& e) {
          refuse(path, tline, tk, "unknown key for 'train' (see hands train --help)");
        }
        if (!seen.insert(tk).second) refuse(path, tline, tk, "given twice (in [train] and [grid]?)");
        if (key == "train") {
          std::string v;
          if (!scalar_text(v2, v)) {
            refuse(path, tline, tk, "expected a single value in [train] (lists of values go in [grid])");
          }
          fixed.push_back({tk, v, line_of(v2)});
        } else {
          const toml::array* arr = v2.as_array();
          if (!arr) refuse(path, tline, tk, "expected a list of values in [grid] (single values go in [train])");
          if (arr->empty()) refuse(path, tline, tk, "empty list: the grid would have no runs");
          Axis axis{tk, tline, {}};
          std::set<std::string> distinct;
          for (const toml::node& el : *arr) {
            std::string v;
            if (!scalar_text(el, v)) refuse(path, line_of(el), tk, "expected single values in the list");
            if (!distinct.insert(v).second) refuse(path, line_of(el), tk, "value '" + v + "' is listed twice");
            axis.values.push_back({tk, v, line_of(el)});
          }
          axes.push_back(std::move(axis));
        }
      }
    } else {
      refuse(path, line, key, "unknown key (a sweep file has name, seeds, [train], [grid] and [launch])");
    }
  }
  if (sw.name.empty()) refuse(path, 1, "name", "missing: a sweep file starts with name = \"...\"");
  if (!have_seeds) refuse(path, seeds_line, "seeds", "missing: list the seeds, e.g. seeds = [1, 2, 3]");
  // toml++ keeps a table's keys sorted; the documented order is the file's.
  std::stable_sort(axes.begin(), axes.end(), [](const Axis& a, const Axis& b) { return a.line < b.line; });
  for (const auto& a : axes) sw.axes.push_back(a.key);

  // The product, first axis slowest, seeds fastest.
  size_t total = sw.seeds.size();
  for (const auto& a : axes) total *= a.values.size();
  std::vector<size_t> at(axes.size(), 0);
  for (size_t index = 0; index < total; ++index) {
    SweepRun run;
    run.index = static_cast<int>(index);
    size_t rest = index;
    const size_t seed_i = rest % sw.seeds.size();
    rest /= sw.seeds.size();
    for (size_t a = axes.size(); a-- > 0;) {
      at[a] = rest % axes[a].values.size();
      rest /= axes[a].values.size();
    }
    run.keys = fixed;
    for (size_t a = 0; a < axes.size(); ++a) run.keys.push_back(axes[a].values[at[a]]);
    run.keys.push_back({"seed", sw.seeds[seed_i], seeds_line});
    // Checked as `hands train` would check it, naming where the refused value is written.
    Args args = train_args();
    for (const auto& v : run.keys) {
      try {
        args.set(v.key, v.value);
      } catch (const ArgError& e) {
        refuse(path, v.line, v.key, std::string(e.what()).substr(v.key.size() + 2));
      }
    }
    try {
      check_train_args(args);
    } catch (const ArgError& e) {
      int line = 1;
      for (const auto& v : run.keys) {
        if (v.key == e.key()) line = v.line;
      }
      refuse(path, line, e.key(), std::string(e.what()).substr(e.key().size() + 2));
    }
    sw.runs.push_back(std::move(run));
  }
  return sw;
}

Args sweep_run_args(const SweepRun& run, const std::string& run_dir) {
  Args a = train_args();
  for (const auto& v : run.keys) a.set(v.key, v.value);
  a.set("run_dir", run_dir);
  // learner=dagger's frames are derived (epochs), as its run's config.txt will have them.
  if (a.get_string("learner") == "dagger") apply_learner_defaults(a);
  return a;
}

std::string sweep_json(const Sweep& sw) {
  ojson j;
  j["name"] = sw.name;
  j["file"] = fs::absolute(sw.file).string();
  j["axes"] = sw.axes;
  j["seeds"] = sw.seeds;
  j["runs"] = ojson::array();
  for (const auto& r : sw.runs) {
    ojson row;
    row["index"] = r.index;
    row["dir"] = "runs/" + std::to_string(r.index);
    const Args a = sweep_run_args(r, "");
    row["task"] = a.get_string("task");
    row["agent"] = a.get_string("agent");
    row["seed"] = a.get_int("seed");
    ojson keys = ojson::object();
    for (const auto& v : r.keys) keys[v.key] = v.value;
    row["keys"] = keys;
    j["runs"].push_back(row);
  }
  return j.dump(1) + "\n";
}

Sweep parse_sweep_json(const std::string& text, const std::string& where) {
  Sweep sw;
  try {
    const ojson j = ojson::parse(text);
    sw.name = j.at("name").get<std::string>();
    sw.file = j.at("file").get<std::string>();
    sw.axes = j.at("axes").get<std::vector<std::string>>();
    sw.seeds = j.at("seeds").get<std::vector<std::string>>();
    for (const auto& row : j.at("runs")) {
      SweepRun r;
      r.index = row.at("index").get<int>();
      if (r.index != static_cast<int>(sw.runs.size())) throw Error("runs are not numbered 0..N-1");
      for (const auto& [k, v] : row.at("keys").items()) r.keys.push_back({k, v.get<std::string>(), 0});
      sw.runs.push_back(std::move(r));
    }
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  } catch (const std::exception& e) {
    throw Error(where + ": not a sweep table (" + std::string(e.what()) + ")");
  }
  return sw;
}

namespace {

std::string runs_csv(const Sweep& sw) {
  std::vector<std::string> cols = {"task", "agent", "seed"};
  for (const auto& a : sw.axes) {
    if (std::find(cols.begin(), cols.end(), a) == cols.end()) cols.push_back(a);
  }
  std::string out = "index,dir";
  for (const auto& c : cols) out += "," + c;
  out += "\n";
  for (const auto& r : sw.runs) {
    const Args a = sweep_run_args(r, "");
    out += std::to_string(r.index) + ",runs/" + std::to_string(r.index);
    for (const auto& c : cols) out += "," + a.get_string(c);
    out += "\n";
  }
  return out;
}

Sweep read_sweep_dir(const fs::path& dir) {
  const fs::path p = dir / "sweep.json";
  if (!fs::is_regular_file(p)) throw ArgError("dir", "no sweep at " + dir.string() + " (" + p.string() + " is missing)");
  return parse_sweep_json(read_file(p.string()), p.string());
}

bool same_runs(const Sweep& a, const Sweep& b) {
  if (a.runs.size() != b.runs.size()) return false;
  for (size_t i = 0; i < a.runs.size(); ++i) {
    std::map<std::string, std::string> ka, kb;
    for (const auto& v : a.runs[i].keys) ka[v.key] = v.value;
    for (const auto& v : b.runs[i].keys) kb[v.key] = v.value;
    if (ka != kb) return false;
  }
  return true;
}

// Writes (or checks) the sweep directory's own files: a directory holds one sweep, forever.
void prepare_dir(const Sweep& sw, const fs::path& dir) {
  const fs::path table = dir / "sweep.json";
  if (fs::exists(table)) {
    const Sweep old = parse_sweep_json(read_file(table.string()), table.string());
    if (!same_runs(old, sw)) {
      throw ArgError("dir", dir.string() + " holds another sweep (" + old.name + ", " +
                                std::to_string(old.runs.size()) + " runs from " + old.file +
                                "); use another dir= or remove it");
    }
  }
  fs::create_directories(dir / "runs");
  fs::create_directories(dir / "logs");
  write_file_atomic((dir / "sweep.toml").string(), read_file(sw.file));
  write_file_atomic((dir / "runs.csv").string(), runs_csv(sw));
  write_file_atomic(table.string(), sweep_json(sw));
}

// What a run directory says about its run.
struct RunState {
  std::string state = "pending";  // pending, running, interrupted, stopped, done, failed
  int attempts = 0;
  int64_t frames = 0;
  double train = -1, test = -1;   // last evaluation's success
  std::string last_code;          // exit code of the last attempt that ended
};

// Whether a live process holds the run's lock (sweep-task takes it for the whole attempt; the
// kernel drops it however the process ends, kill -9 included).
bool run_lock_held(const fs::path& run_dir) {
  const int fd = ::open((run_dir / "lock").c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool held = ::flock(fd, LOCK_SH | LOCK_NB) != 0 && errno == EWOULDBLOCK;
  ::close(fd);  // drops the probe's own lock, if it got one
  return held;
}

RunState read_run_state(const fs::path& run_dir) {
  RunState s;
  if (!fs::exists(run_dir)) return s;
  std::ifstream f(run_dir / "attempts.log");
  std::string line, last;
  while (std::getline(f, line)) {
    if (line.rfind("start ", 0) == 0) s.attempts += 1;
    if (!line.empty()) last = line;
  }
  // An attempt that started and never said how it ended: running, or killed (kill -9, a node
  // crash) if nothing holds its lock — the next launch resumes it from its checkpoint.
  if (last.rfind("start ", 0) == 0) s.state = run_lock_held(run_dir) ? "running" : "interrupted";
  if (last.rfind("end ", 0) == 0) {
    const size_t at = last.find("code=");
    if (at != std::string::npos) s.last_code = last.substr(at + 5, last.find(' ', at) - at - 5);
    // 130/143/138: stopped by a signal after its checkpoint; anything else ended it badly.
    s.state = s.last_code == "130" || s.last_code == "143" || s.last_code == "138" || s.last_code == "0"
                  ? "stopped"
                  : "failed";
  }
  if (fs::exists(run_dir / "FAILED")) s.state = "failed";
  if (fs::exists(run_dir / "DONE")) s.state = "done";
  const auto tr = split(last_line(run_dir / "train.csv"), ',');
  if (!tr.empty() && !tr[0].empty() && tr[0] != "frame") s.frames = std::atoll(tr[0].c_str());
  const auto ev = split(last_line(run_dir / "eval.csv"), ',');
  if (ev.size() >= 5 && ev[0] != "frame") {
    s.train = std::atof(ev[3].c_str());
    s.test = std::atof(ev[4].c_str());
    s.frames = std::max<int64_t>(s.frames, std::atoll(ev[0].c_str()));
  }
  return s;
}

std::string pct(double v) { return v < 0 ? "-" : std::to_string(int(100 * v + 0.5)) + "%"; }

std::string run_label(const SweepRun& r) {
  std::string out;
  for (const auto& v : r.keys) {
    if (v.key == "task" || v.key == "agent" || v.key == "seed") out += (out.empty() ? "" : " ") + v.key + "=" + v.value;
  }
  return out;
}

// The indices given by only= ("" = all), checked against the sweep.
std::vector<int> selected(const std::string& only, size_t n) {
  std::vector<int> out;
  if (only.empty()) {
    for (size_t i = 0; i < n; ++i) out.push_back(static_cast<int>(i));
    return out;
  }
  for (const auto& w : split(only, ',')) {
    int v = -1;
    const auto r = std::from_chars(w.data(), w.data() + w.size(), v);
    if (r.ec != std::errc() || r.ptr != w.data() + w.size() || v < 0 || static_cast<size_t>(v) >= n) {
      throw ArgError("only", "'" + w + "' is not a run index in [0, " + std::to_string(n - 1) + "]");
    }
    out.push_back(v);
  }
  return out;
}

// "0-3,5,7-9" for Slurm's --array.
std::string index_ranges(const std::vector<int>& idx) {
  std::string out;
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j + 1 < idx.size() && idx[j + 1] == idx[j] + 1) ++j;
    if (!out.empty()) out += ',';
    out += std::to_string(idx[i]);
    if (j > i) {
      out += '-';
      out += std::to_string(idx[j]);
    }
    i = j + 1;
  }
  return out;
}

volatile std::sig_atomic_t g_stop = 0;
void on_stop(int sig) { g_stop = sig; }

// --- local backend -------------------------------------------------------------------------------

int run_local(const Sweep& sw, const fs::path& dir, const std::vector<int>& queued, int jobs, int threads) {
  const std::string exe = self_exe();
  const int per_run = std::max(1, threads / jobs);
  std::vector<int64_t> total(sw.runs.size(), 0);
  for (const auto& r : sw.runs) total[r.index] = sweep_run_args(r, "").get_int("frames");
  std::deque<int> pending;
  int done = 0, failed = 0, stopped = 0;
  for (int i : queued) {
    if (fs::exists(dir / "runs" / std::to_string(i) / "DONE")) {
      ++done;
    } else {
      pending.push_back(i);
    }
  }
  std::printf("hands sweep %s: %zu runs, %d already done, %zu to run, %d at once, %d threads each -> %s\n",
              sw.name.c_str(), queued.size(), done, pending.size(), jobs, per_run, dir.c_str());
  std::fflush(stdout);
  g_stop = 0;
  std::signal(SIGINT, on_stop);
  std::signal(SIGTERM, on_stop);
  std::map<pid_t, int> running;  // pid -> run index
  bool forwarded = false;
  Progress progress(0.5, stderr, 60.0);
  struct Sample {
    double t;
    int64_t frames;
  };
  std::deque<Sample> window;
  Stopwatch clock;
  auto event = [&](const std::string& text) {
    progress.finish();
    std::printf("[%s] %s\n", utc_now().c_str(), text.c_str());
    std::fflush(stdout);
  };
  double last_poll = -1e9;
  int64_t frames_done = 0, frames_all = 0;
  while (!pending.empty() || !running.empty()) {
    while (!g_stop && !pending.empty() && static_cast<int>(running.size()) < jobs) {
      const int i = pending.front();
      pending.pop_front();
      const std::string log = (dir / "logs" / ("local_" + std::to_string(i) + ".out")).string();
      std::vector<std::string> argv_s = {exe, "sweep-task", "dir=" + dir.string(), "index=" + std::to_string(i),
                                         "threads=" + std::to_string(per_run)};
      const pid_t pid = ::fork();
      if (pid < 0) throw Error("fork failed");
      if (pid == 0) {
        const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
        if (fd >= 0) {
          ::dup2(fd, 1);
          ::dup2(fd, 2);
          ::close(fd);
        }
        std::signal(SIGINT, SIG_DFL);
        std::signal(SIGTERM, SIG_DFL);
        std::vector<char*> argv;
        for (auto& s : argv_s) argv.push_back(s.data());
        argv.push_back(nullptr);
        ::execv(exe.c_str(), argv.data());
        ::_exit(127);
      }
      running[pid] = i;
      event("run " + std::to_string(i) + " started (" + run_label(sw.runs[i]) + "), log " + log);
    }
    if (g_stop && !forwarded) {
      // Every running run checkpoints and stops (a terminal's Ctrl-C reaches them too).
      event("stopping: each running run writes its checkpoint");
      for (const auto& [pid, i] : running) ::kill(pid, SIGTERM);
      forwarded = true;
      pending.clear();
    }
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0 && running.count(pid)) {
      const int i = running[pid];
      running.erase(pid);
      const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      const std::string log = "logs/local_" + std::to_string(i) + ".out";
      // A run killed before it could say so (SIGKILL, a crash) would look running forever.
      const fs::path rd = dir / "runs" / std::to_string(i);
      const std::string was = read_run_state(rd).state;
      if (was == "running" || was == "interrupted") {
        append_line(rd / "attempts.log", "end attempt=" + std::to_string(read_run_state(rd).attempts) + " time=" +
                                             utc_now() + " code=" + std::to_string(code) + " by=launcher");
      }
      if (code == 0 && fs::exists(dir / "runs" / std::to_string(i) / "DONE")) {
        ++done;
        event("run " + std::to_string(i) + " done");
      } else if (code == 130 || code == 143 || code == 138) {
        ++stopped;
        event("run " + std::to_string(i) + " stopped at its checkpoint (exit " + std::to_string(code) + ")");
      } else {
        ++failed;
        event("run " + std::to_string(i) + " FAILED (exit " + std::to_string(code) + "), see " + (dir / log).string());
      }
      last_poll = -1e9;
      continue;
    }
    const double now = clock.seconds();
    if (now - last_poll >= 2.0) {
      last_poll = now;
      frames_done = frames_all = 0;
      for (int i : queued) {
        frames_all += total[i];
        const fs::path rd = dir / "runs" / std::to_string(i);
        frames_done += fs::exists(rd / "DONE") ? total[i] : std::min(total[i], read_run_state(rd).frames);
      }
      window.push_back({now, frames_done});
      while (window.size() > 2 && now - window[1].t >= 300.0) window.pop_front();
    }
    double rate = 0;
    if (window.size() >= 2) rate = double(window.back().frames - window.front().frames) / (window.back().t - window.front().t);
    char buf[320];
    std::snprintf(buf, sizeof(buf), "sweep %s: %d done, %zu running, %zu pending, %d failed of %zu | frames %s/%s | ETA %s",
                  sw.name.c_str(), done, running.size(), pending.size(), failed, queued.size(),
                  format_count(double(frames_done)).c_str(), format_count(double(frames_all)).c_str(),
                  rate > 0 ? format_duration(double(frames_all - frames_done) / rate).c_str() : "?");
    progress.update(buf);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  progress.finish();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  std::printf("hands sweep %s: %d of %zu done, %d failed, %d stopped; hands sweep status dir=%s\n", sw.name.c_str(),
              done, queued.size(), failed, stopped, dir.c_str());
  if (g_stop) return 128 + int(g_stop);
  return failed > 0 || stopped > 0 ? 1 : 0;
}

// --- Slurm backend -------------------------------------------------------------------------------

std::string sbatch_script(const Sweep& sw, const fs::path& dir, const std::vector<int>& queued, const Args& a,
                          const std::string& mem) {
  const int jobs = static_cast<int>(a.get_int("jobs"));
  const int cpus = static_cast<int>(a.get_int("cpus_per_task"));
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# hands sweep " << sw.name << ": " << queued.size() << " runs of " << sw.file << " as one Slurm job array\n"
    << "# (written by `hands sweep backend=slurm`; the array task id is the run index, run I lives in\n"
    << "# " << (dir / "runs").string() << "/I whatever job id Slurm gives it).\n"
    << "#SBATCH --job-name=hands-" << sw.name << "\n"
    << "#SBATCH --array=" << index_ranges(queued) << "%" << jobs << "\n"
    << "#SBATCH --requeue\n"
    << "#SBATCH --open-mode=append\n"
    << "#SBATCH --signal=B:USR1@120\n"
    << "#SBATCH --output=" << (dir / "logs").string() << "/%A_%a.out\n"
    << "#SBATCH --cpus-per-task=" << cpus << "\n"
    << "#SBATCH --mem=" << mem << "\n"
    << "#SBATCH --time=" << a.get_string("time") << "\n";
  if (!a.get_string("partition").empty()) s << "#SBATCH --partition=" << a.get_string("partition") << "\n";
  s << "# USR1 (120 s before the time limit, or `scancel -s USR1 -b`): checkpoint, `scontrol requeue`, exit.\n"
    << "# SIGTERM (preemption, scancel): checkpoint and exit. A restarted task resumes from its checkpoint;\n"
    << "# a finished one (runs/I/DONE) exits at once. `exec`: the batch shell's signals reach hands itself.\n"
    << "exec " << shell_quote(self_exe()) << " sweep-task dir=" << shell_quote(fs::absolute(dir).string())
    << " index=\"$SLURM_ARRAY_TASK_ID\" threads=\"${SLURM_CPUS_PER_TASK:-" << cpus << "}\"\n";
  return s.str();
}

std::string run_table(const Sweep& sw, const std::vector<int>& queued) {
  std::string out;
  const std::string csv = runs_csv(sw);
  const auto lines = split(csv, '\n');
  out += lines[0] + "\n";
  for (int i : queued) out += lines[static_cast<size_t>(i) + 1] + "\n";
  return out;
}

int run_slurm(const Sweep& sw, const fs::path& dir, const std::vector<int>& selection, const Args& a) {
  // Finished runs are not queued again (their task would only exit at once).
  std::vector<int> queued;
  for (int i : selection) {
    if (!fs::exists(dir / "runs" / std::to_string(i) / "DONE")) queued.push_back(i);
  }
  if (queued.empty()) {
    std::printf("hands sweep %s: all %zu runs are done in %s; nothing to submit\n", sw.name.c_str(), selection.size(),
                dir.c_str());
    return 0;
  }
  std::string mem = a.get_string("mem");
  if (mem.empty()) {
    // The replay file (memory-mapped, so it counts against the job's memory as it fills) plus
    // room for the agent, the renderer and the page cache of the logs.
    uint64_t most = 0;
    for (int i : queued) most = std::max(most, train_memory_bytes(sweep_run_args(sw.runs[i], "")));
    const uint64_t mib = (most >> 20) + 3072;
    mem = std::to_string((mib + 1023) / 1024) + "G";
  }
  const std::string script = sbatch_script(sw, dir, queued, a, mem);
  if (a.get_bool("dry_run")) {
    std::printf("%s\n# run table (%zu runs)\n%s", script.c_str(), queued.size(), run_table(sw, queued).c_str());
    return 0;
  }
  std::string version;
  if (run_command("sbatch --version", version) != 0) {
    throw Error("backend=slurm needs sbatch, which does not run here (" + version.substr(0, version.find('\n')) +
                "); dry_run=1 prints the script");
  }
  prepare_dir(sw, dir);
  const fs::path path = dir / "sbatch.sh";
  write_file_atomic(path.string(), script);
  fs::permissions(path, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
  std::string out;
  const int code = run_command("sbatch --parsable " + shell_quote(path.string()), out);
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  if (code != 0) throw Error("sbatch failed (exit " + std::to_string(code) + "): " + out);
  const std::string job = out.substr(0, out.find(';'));
  append_line(dir / "slurm_jobs.txt", job);
  std::printf("submitted array job %s: %zu runs, at most %lld at once; logs in %s/logs, hands sweep status dir=%s\n",
              job.c_str(), queued.size(), static_cast<long long>(a.get_int("jobs")), dir.c_str(), dir.c_str());
  return 0;
}

}  // namespace

Args sweep_args() {
  return Args("sweep",
              "Runs a sweep file's runs (see sweeps/ and README \"Running a study\"): locally, up to jobs=K\n"
              "at once, or as one Slurm job array. Finished runs (runs/<index>/DONE) are skipped,\n"
              "interrupted ones resume from their checkpoints. `hands sweep status dir=...` shows them.\n"
              "The sweep file's [launch] table gives defaults for these keys.",
              {
                  ArgSpec::string("file", "", "the sweep file (TOML)"),
                  ArgSpec::choice("backend", "local", {"local", "slurm"}, "where the runs go"),
                  ArgSpec::string("dir", "", "the sweep directory (default runs/<name>)"),
                  ArgSpec::integer("jobs", 1, 1, 100000, "runs at once (local processes, or the array's %K throttle)"),
                  ArgSpec::integer("threads", 0, 0, 1024, "local: threads split between the jobs (0 = all cores)"),
                  ArgSpec::integer("cpus_per_task", 2, 1, 1024, "slurm: --cpus-per-task (each run's threads)"),
                  ArgSpec::string("time", "1-00:00:00", "slurm: --time of each array task (a run that reaches it "
                                                       "requeues itself and resumes)"),
                  ArgSpec::string("mem", "", "slurm: --mem (default: the largest replay file + 3 GiB)"),
                  ArgSpec::string("partition", "", "slurm: --partition (default: the cluster's)"),
                  ArgSpec::boolean("dry_run", false, "slurm: print the script and the run table, submit nothing"),
                  ArgSpec::string("only", "", "comma-separated run indices (default: all)"),
              });
}

int sweep(const Args& given) {
  if (given.get_string("file").empty()) throw ArgError("file", "missing: hands sweep file=SWEEP.toml");
  const Sweep sw = load_sweep(given.get_string("file"));
  // [launch] gives defaults; the command line wins.
  Args a = given;
  for (const auto& v : sw.launch) {
    if (v.key == "file" || v.key == "dir" || v.key == "only" || v.key == "dry_run") {
      refuse(sw.file, v.line, v.key, "not a [launch] key (give it on the command line)");
    }
    if (given.given(v.key)) continue;
    try {
      a.set(v.key, v.value);
    } catch (const ArgError& e) {
      refuse(sw.file, v.line, v.key, std::string(e.what()).substr(v.key.size() + 2));
    }
  }
  const fs::path dir = a.get_string("dir").empty() ? fs::path("runs") / sw.name : fs::path(a.get_string("dir"));
  const std::vector<int> queued = selected(a.get_string("only"), sw.runs.size());
  if (a.get_string("backend") == "slurm") return run_slurm(sw, fs::absolute(dir), queued, a);
  if (a.get_bool("dry_run")) throw ArgError("dry_run", "only for backend=slurm");
  prepare_dir(sw, dir);
  const int threads = a.get_int("threads") > 0 ? static_cast<int>(a.get_int("threads")) : hardware_threads();
  return run_local(sw, dir, queued, static_cast<int>(a.get_int("jobs")), threads);
}

Args sweep_status_args() {
  return Args("sweep status",
              "The runs of a sweep directory: state (pending, running, stopped, done, failed), attempts,\n"
              "frames, the last evaluation's train/test success, from the run directories' own files;\n"
              "plus each array task's Slurm state where squeue answers.",
              {ArgSpec::string("dir", "", "the sweep directory")});
}

int sweep_status(const Args& a) {
  if (a.get_string("dir").empty()) throw ArgError("dir", "missing: hands sweep status dir=SWEEP_DIR");
  const fs::path dir = a.get_string("dir");
  const Sweep sw = read_sweep_dir(dir);
  // Slurm's view of the array tasks, if a Slurm answers (squeue only: no accounting needed).
  std::map<int, std::string> slurm;
  bool have_slurm = false;
  if (fs::exists(dir / "slurm_jobs.txt")) {
    std::ifstream f(dir / "slurm_jobs.txt");
    std::string job, ids;
    while (std::getline(f, job)) {
      if (!job.empty()) ids += (ids.empty() ? "" : ",") + job;
    }
    std::string out;
    if (!ids.empty() && run_command("squeue -h -r -j " + shell_quote(ids) + " -o '%K %T %r'", out) == 0) {
      have_slurm = true;
      for (const auto& line : split(out, '\n')) {
        const auto w = split(line, ' ');
        if (w.size() >= 2 && !w[0].empty() && std::isdigit(static_cast<unsigned char>(w[0][0]))) {
          slurm[std::atoi(w[0].c_str())] = w[1] + (w.size() >= 3 && w[2] != "None" ? " (" + w[2] + ")" : "");
        }
      }
    }
  }
  std::printf("sweep %s (%s), %zu runs\n", sw.name.c_str(), sw.file.c_str(), sw.runs.size());
  std::printf("%5s  %-8s %8s %17s %6s %6s  %s%s\n", "index", "state", "attempts", "frames", "train", "test",
              have_slurm ? "slurm  " : "", "run");
  std::map<std::string, int> counts;
  for (const auto& r : sw.runs) {
    const RunState s = read_run_state(dir / "runs" / std::to_string(r.index));
    counts[s.state] += 1;
    const int64_t total = sweep_run_args(r, "").get_int("frames");
    const std::string frames = format_count(double(s.frames)) + "/" + format_count(double(total));
    std::string sl;
    if (have_slurm) sl = (slurm.count(r.index) ? slurm[r.index] : std::string("-")) + "  ";
    std::printf("%5d  %-8s %8d %17s %6s %6s  %s%s\n", r.index, s.state.c_str(), s.attempts, frames.c_str(),
                pct(s.train).c_str(), pct(s.test).c_str(), sl.c_str(), run_label(r).c_str());
  }
  std::string line;
  for (const auto& [k, n] : counts) line += (line.empty() ? "" : ", ") + std::to_string(n) + " " + k;
  std::printf("%s\n", line.c_str());
  return 0;
}

Args sweep_task_args() {
  return Args("sweep-task",
              "Runs one run of a sweep directory (what sbatch.sh and the local launcher start): resumes\n"
              "it from its checkpoint if it has one, writes DONE last; exits at once if DONE exists.\n"
              "On USR1 it checkpoints and, under Slurm, requeues its own job (scontrol requeue).",
              {
                  ArgSpec::string("dir", "", "the sweep directory"),
                  ArgSpec::integer("index", -1, -1, 1000000, "the run index (SLURM_ARRAY_TASK_ID)"),
                  ArgSpec::integer("threads", 0, 0, 1024, "worker threads (0 = SLURM_CPUS_PER_TASK, else all cores)"),
                  ArgSpec::integer("halt_at", 0, 0, int64_t{1} << 40,
                                   "checkpoint and stop at this frame, as a preemption would (tests)"),
                  ArgSpec::integer("lock_wait", 60, 0, 86400,
                                   "seconds to wait for another process running this run to end"),
              });
}

int sweep_task(const Args& a) {
  if (a.get_string("dir").empty()) throw ArgError("dir", "missing: hands sweep-task dir=SWEEP_DIR index=I");
  const fs::path dir = a.get_string("dir");
  const Sweep sw = read_sweep_dir(dir);
  const int64_t index = a.get_int("index");
  if (index < 0 || index >= static_cast<int64_t>(sw.runs.size())) {
    throw ArgError("index", std::to_string(index) + " is not a run of " + dir.string() + " (0.." +
                                std::to_string(sw.runs.size() - 1) + ")");
  }
  const SweepRun& run = sw.runs[static_cast<size_t>(index)];
  const fs::path rd = dir / "runs" / std::to_string(index);
  if (fs::exists(rd / "DONE")) {
    std::printf("run %lld of sweep %s is done (%s); nothing to do\n", static_cast<long long>(index), sw.name.c_str(),
                (rd / "DONE").c_str());
    return 0;
  }
  fs::create_directories(rd);
  // One process per run at a time: a requeued Slurm task may start while the attempt it replaces
  // still writes its checkpoint, or a local launcher may be pointed at a directory Slurm runs.
  // The lock goes with the process (closed on exit, however it ends).
  struct Fd {
    int fd;
    ~Fd() {
      if (fd >= 0) ::close(fd);
    }
  } lock{::open((rd / "lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644)};
  if (lock.fd < 0) throw Error("cannot open " + (rd / "lock").string());
  for (int64_t waited = 0;; ++waited) {
    if (::flock(lock.fd, LOCK_EX | LOCK_NB) == 0) break;
    if (errno != EWOULDBLOCK) {
      std::printf("warning: no file locks on %s (%s); running unlocked\n", rd.c_str(), std::strerror(errno));
      break;
    }
    if (waited >= a.get_int("lock_wait")) {
      throw Error("run " + std::to_string(index) + " (" + rd.string() + ") is being run by another process");
    }
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  if (fs::exists(rd / "DONE")) {  // finished while we waited
    std::printf("run %lld of sweep %s is done; nothing to do\n", static_cast<long long>(index), sw.name.c_str());
    return 0;
  }
  const RunState before = read_run_state(rd);
  const int attempt = before.attempts + 1;
  const std::string restarts = env_or("SLURM_RESTART_COUNT", "0");
  const std::string job = std::getenv("SLURM_ARRAY_JOB_ID")
                              ? env_or("SLURM_ARRAY_JOB_ID", "") + "_" + env_or("SLURM_ARRAY_TASK_ID", "")
                              : std::string("-");
  char host[256] = "?";
  ::gethostname(host, sizeof(host) - 1);
  const bool resume = fs::exists(rd / "checkpoint.bin");
  std::printf("==== hands sweep-task: sweep %s run %lld (%s), attempt %d, SLURM_RESTART_COUNT=%s, job %s, "
              "host %s, %s, %s ====\n",
              sw.name.c_str(), static_cast<long long>(index), run_label(run).c_str(), attempt, restarts.c_str(),
              job.c_str(), host, utc_now().c_str(), resume ? "resuming from its checkpoint" : "starting");
  std::fflush(stdout);
  fs::remove(rd / "FAILED");
  append_line(rd / "attempts.log", "start attempt=" + std::to_string(attempt) + " time=" + utc_now() +
                                       " restart_count=" + restarts + " job=" + job + " host=" + host +
                                       " pid=" + std::to_string(::getpid()) + (resume ? " resume=1" : " resume=0"));
  int threads = static_cast<int>(a.get_int("threads"));
  if (threads == 0) threads = std::atoi(env_or("SLURM_CPUS_PER_TASK", "0").c_str());
  Args t = train_args();
  if (resume) {
    t.set("resume", rd.string());
  } else {
    t = sweep_run_args(run, rd.string());
  }
  t.set("threads", std::to_string(std::max(0, threads)));
  if (a.get_int("halt_at") > 0) t.set("halt_at", std::to_string(a.get_int("halt_at")));
  int code = 0;
  try {
    code = train(t);
  } catch (const std::exception& e) {
    write_file_atomic((rd / "FAILED").string(), std::string(e.what()) + "\n");
    append_line(rd / "attempts.log", "end attempt=" + std::to_string(attempt) + " time=" + utc_now() + " code=failed");
    throw;
  }
  const RunState after = read_run_state(rd);
  append_line(rd / "attempts.log", "end attempt=" + std::to_string(attempt) + " time=" + utc_now() +
                                       " code=" + std::to_string(code) + " frames=" + std::to_string(after.frames));
  if (code == 0) {
    write_file_atomic((rd / "DONE").string(), "attempts=" + std::to_string(attempt) + "\ntime=" + utc_now() + "\n");
    std::printf("==== run %lld done ====\n", static_cast<long long>(index));
    return 0;
  }
  if (code == 138 && std::getenv("SLURM_JOB_ID")) {
    // USR1: Slurm's warning before the time limit (or a test's preemption). The checkpoint is
    // written; put this job back in the queue, it resumes from there.
    std::string out;
    const std::string id = env_or("SLURM_JOB_ID", "");
    const int rc = run_command("scontrol requeue " + shell_quote(id), out);
    std::printf("==== run %lld: checkpoint written, scontrol requeue %s -> %s%s ====\n", static_cast<long long>(index),
                id.c_str(), rc == 0 ? "requeued" : "FAILED: ", rc == 0 ? "" : out.c_str());
    std::fflush(stdout);
  }
  return code;
}

}  // namespace hands::tools
