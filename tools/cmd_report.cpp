// `hands report dir=SWEEP_DIR | runs=DIR,DIR,...`: a study's runs as the paper's table and
// figures (FACTS.md §6, rliable's statistics, shared/docs/STUDIES.md §2):
//   - per run, the `top` (3) highest test success rates over its evaluations, and the same for
//     train success; a run with a shift family (the cube suite) has one value per evaluation, the
//     mean over its family's out-of-distribution test distributions, and contributes the mean of
//     its top 3 (pool=mean, Table 1's protocol), or the top 3 of each test distribution, pooled
//     (pool=each); its task:family is its stratum;
//   - per agent, those values pooled over tasks and seeds: mean, median, IQM and a percentile
//     stratified-bootstrap interval of the IQM (tasks are the strata);
//   - report.md (Table 2's layout), report.csv (one row per agent and split), runs.csv (one row
//     per run), learning curves per task and the aggregate IQM figure.
// It reads only the run directories' own files (config.txt, eval.csv, DONE or summary.txt,
// FAILED), so it works on a sweep's `runs/<index>/` as on hand-picked `hands train` runs. Runs that are not finished
// or failed are listed in the report with the reason, never dropped silently.
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/plot.hpp"
#include "core/stats.hpp"
#include "tools/commands.hpp"

namespace hands::tools {

namespace {

namespace fs = std::filesystem;

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  size_t at = 0;
  while (at <= s.size()) {
    const size_t end = s.find(sep, at);
    out.push_back(s.substr(at, end == std::string::npos ? std::string::npos : end - at));
    if (end == std::string::npos) break;
    at = end + 1;
  }
  return out;
}

bool parse_number(const std::string& s, double& v) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return errno == 0 && end == s.c_str() + s.size() && std::isfinite(v);
}

bool parse_int(const std::string& s, int64_t& v) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  v = std::strtoll(s.c_str(), &end, 10);
  return errno == 0 && end == s.c_str() + s.size();
}

// A bad run file is the user's input being wrong: one line naming the file, exit 2.
[[noreturn]] void bad_file(const std::string& path, const std::string& what) { throw ArgError(path, what); }

// eval.csv, strictly: a header with frame/train_success/test_success, then rows of finite numbers
// of the header's width, success rates in [0, 1].
struct Evals {
  std::vector<double> frame, train, test;
};
Evals read_evals(const std::string& path) {
  const std::string text = read_file(path);
  const std::vector<std::string> lines = split(text, '\n');
  Evals ev;
  std::vector<std::string> header;
  int f = -1, tr = -1, te = -1;
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    std::string line = lines[ln];
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) {
      if (ln + 1 == lines.size()) break;  // the final newline
      bad_file(path, "line " + std::to_string(ln + 1) + " is empty");
    }
    const std::vector<std::string> cells = split(line, ',');
    if (header.empty()) {
      header = cells;
      for (size_t i = 0; i < cells.size(); ++i) {
        if (cells[i] == "frame") f = int(i);
        if (cells[i] == "train_success") tr = int(i);
        if (cells[i] == "test_success") te = int(i);
      }
      if (f < 0 || tr < 0 || te < 0) bad_file(path, "header lacks frame, train_success or test_success");
      continue;
    }
    if (cells.size() != header.size()) {
      bad_file(path, "line " + std::to_string(ln + 1) + " has " + std::to_string(cells.size()) + " cells, the header " +
                         std::to_string(header.size()));
    }
    double v[3];
    const int idx[3] = {f, tr, te};
    for (int k = 0; k < 3; ++k) {
      if (!parse_number(cells[size_t(idx[k])], v[k])) {
        bad_file(path, "line " + std::to_string(ln + 1) + ": '" + cells[size_t(idx[k])] + "' is not a number");
      }
    }
    if (v[1] < 0 || v[1] > 1 || v[2] < 0 || v[2] > 1) {
      bad_file(path, "line " + std::to_string(ln + 1) + ": a success rate outside [0, 1]");
    }
    if (!ev.frame.empty() && v[0] <= ev.frame.back()) {
      bad_file(path, "line " + std::to_string(ln + 1) + ": frames do not increase");
    }
    ev.frame.push_back(v[0]);
    ev.train.push_back(v[1]);
    ev.test.push_back(v[2]);
  }
  if (header.empty()) bad_file(path, "empty (no header)");
  return ev;
}

enum class State { Done, Incomplete, Failed, NotStarted };
const char* state_name(State s) {
  switch (s) {
    case State::Done: return "done";
    case State::Incomplete: return "incomplete";
    case State::Failed: return "failed";
    case State::NotStarted: return "not started";
  }
  return "?";
}

struct Run {
  std::string dir;
  std::map<std::string, std::string> config;
  std::string task, agent, group;  // group: the agent, plus any other key the runs vary
  int64_t seed = 0, frames = 0, eval_every = 0, expected_evals = 0;
  Evals evals;
  State state = State::NotStarted;
  std::string reason;  // why a run is not done
  std::vector<double> top_test, top_train;
  bool used = false;
  // A run with more than one test distribution (the cube suite's shift families): each test
  // distribution's success rate per evaluation (dist_names[k], dist_test[k][i] at evals.frame[i]),
  // from eval_episodes.csv; empty for Meta-World's single test split. dist_ood[k] = 0 for a test
  // distribution that is the family's training set evaluated again (distractors-mix): it is
  // shown, never pooled. dist_train is distribution 0's (train) rate per evaluation.
  std::vector<std::string> dist_names;
  std::vector<std::vector<double>> dist_test;
  std::vector<uint8_t> dist_ood;
  std::vector<double> dist_train;
  // Per evaluation: the mean over the out-of-distribution test distributions (Table 1's value).
  std::vector<double> ood_mean;
};

// A `hands train` run outside a sweep has no DONE marker: it finished if it wrote summary.txt
// (last, atomically) for at least the frames its config asks for.
bool finished_alone(const fs::path& d, int64_t frames) {
  if (!fs::exists(d / "summary.txt")) return false;
  for (const std::string& line : split(read_file((d / "summary.txt").string()), '\n')) {
    int64_t f = 0;
    if (line.rfind("frames=", 0) == 0 && parse_int(line.substr(7), f)) return f >= frames;
  }
  return false;
}

std::string num(double v);

// eval_episodes.csv (one row per evaluation episode with its `distribution`, the line of
// distributions.txt) as each test distribution's success rate at each of eval.csv's frames.
// Returns false (no per-distribution values) for a run with one test distribution and no shift
// family (Meta-World's train/test: eval.csv's test_success is that distribution).
bool read_distributions(const fs::path& d, Run& r, bool shifted) {
  const fs::path names_path = d / "distributions.txt", episodes_path = d / "eval_episodes.csv";
  if (!fs::exists(names_path)) return false;
  // A line is a distribution's name, then optionally a note after a space (`hands train` writes
  // "distractors-mix in-distribution (...)" for a test distribution that is the training set).
  std::vector<std::string> names;
  std::vector<uint8_t> in_dist;
  for (const std::string& line : split(read_file(names_path.string()), '\n')) {
    if (line.empty()) continue;
    const size_t sp = line.find(' ');
    names.push_back(line.substr(0, sp));
    // Not pooled into test success: the training set evaluated again, or a validation sample.
    in_dist.push_back(sp != std::string::npos &&
                      (line.find(" in-distribution", sp) == sp || line.find(" validation", sp) == sp));
  }
  if (names.size() < 2 || (names.size() == 2 && !shifted)) return false;
  if (!fs::exists(episodes_path)) bad_file(episodes_path.string(), "missing (distributions.txt names " +
                                                                      std::to_string(names.size()) + " distributions)");
  const std::vector<std::string> lines = split(read_file(episodes_path.string()), '\n');
  int fcol = -1, scol = -1, dcol = -1;
  size_t width = 0;
  // (frame, distribution) -> (successes, episodes)
  std::map<std::pair<double, int64_t>, std::pair<double, double>> cells;
  for (size_t ln = 0; ln < lines.size(); ++ln) {
    std::string line = lines[ln];
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) {
      if (ln + 1 == lines.size()) break;
      bad_file(episodes_path.string(), "line " + std::to_string(ln + 1) + " is empty");
    }
    const std::vector<std::string> c = split(line, ',');
    if (ln == 0) {
      for (size_t i = 0; i < c.size(); ++i) {
        if (c[i] == "frame") fcol = int(i);
        if (c[i] == "success") scol = int(i);
        if (c[i] == "distribution") dcol = int(i);
      }
      if (fcol < 0 || scol < 0 || dcol < 0) bad_file(episodes_path.string(), "header lacks frame, success or distribution");
      width = c.size();
      continue;
    }
    double frame = 0, success = 0;
    int64_t dist = 0;
    if (c.size() != width || !parse_number(c[size_t(fcol)], frame) || !parse_number(c[size_t(scol)], success) ||
        !parse_int(c[size_t(dcol)], dist) || dist < 0 || dist >= int64_t(names.size()) || success < 0 || success > 1) {
      bad_file(episodes_path.string(), "line " + std::to_string(ln + 1) + " is not an episode row of " +
                                           std::to_string(names.size()) + " distributions");
    }
    auto& cell = cells[{frame, dist}];
    cell.first += success;
    cell.second += 1;
  }
  r.dist_names.assign(names.begin() + 1, names.end());
  r.dist_test.assign(names.size() - 1, {});
  // Runs written before distributions.txt carried the note: a test distribution named as the
  // train one (distractors-mix) is that training set again.
  for (size_t k = 1; k < names.size(); ++k) r.dist_ood.push_back(!in_dist[k] && names[k] != names[0]);
  for (const double frame : r.evals.frame) {
    const auto it = cells.find({frame, int64_t(0)});
    if (it == cells.end()) {
      bad_file(episodes_path.string(), "no episodes of '" + names[0] + "' at frame " + num(frame) + " (eval.csv has it)");
    }
    r.dist_train.push_back(it->second.first / it->second.second);
  }
  for (size_t k = 1; k < names.size(); ++k) {
    for (const double frame : r.evals.frame) {
      const auto it = cells.find({frame, int64_t(k)});
      if (it == cells.end()) {
        bad_file(episodes_path.string(), "no episodes of '" + names[k] + "' at frame " + num(frame) + " (eval.csv has it)");
      }
      r.dist_test[k - 1].push_back(it->second.first / it->second.second);
    }
  }
  size_t n_ood = 0;
  for (uint8_t o : r.dist_ood) n_ood += o;
  if (n_ood == 0) bad_file(names_path.string(), "names no out-of-distribution test distribution");
  r.ood_mean.assign(r.evals.frame.size(), 0.0);
  for (size_t k = 0; k < r.dist_test.size(); ++k) {
    if (!r.dist_ood[k]) continue;
    for (size_t i = 0; i < r.ood_mean.size(); ++i) r.ood_mean[i] += r.dist_test[k][i] / double(n_ood);
  }
  return true;
}

Run read_run(const std::string& dir) {
  Run r;
  r.dir = dir;
  const fs::path d(dir);
  const fs::path cfg = d / "config.txt";
  if (!fs::exists(cfg)) {
    r.state = fs::exists(d / "FAILED") ? State::Failed : State::NotStarted;
    r.reason = "no config.txt";
    return r;
  }
  for (const std::string& raw : split(read_file(cfg.string()), '\n')) {
    if (raw.empty()) continue;
    const size_t eq = raw.find('=');
    if (eq == std::string::npos || eq == 0) bad_file(cfg.string(), "'" + raw + "' is not key=value");
    r.config[raw.substr(0, eq)] = raw.substr(eq + 1);
  }
  for (const char* k : {"task", "agent", "seed", "frames", "eval_every"}) {
    if (!r.config.count(k)) bad_file(cfg.string(), std::string("no '") + k + "' line");
  }
  r.task = r.config["task"];
  // A shift family is its own stratum (Table 1 pools the cube suite's three families), so a
  // run's "task" in the report is the task and its family.
  if (r.config.count("shift") && !r.config["shift"].empty()) r.task += ":" + r.config["shift"];
  r.agent = r.config["agent"];
  if (!parse_int(r.config["seed"], r.seed)) bad_file(cfg.string(), "seed '" + r.config["seed"] + "' is not an integer");
  if (!parse_int(r.config["frames"], r.frames) || r.frames < 1) bad_file(cfg.string(), "bad frames");
  if (!parse_int(r.config["eval_every"], r.eval_every) || r.eval_every < 0) bad_file(cfg.string(), "bad eval_every");
  // `hands train` evaluates every eval_every frames and once more at the end if the last one
  // was earlier: ceil(frames / eval_every) evaluations (one if eval_every is 0).
  r.expected_evals = r.eval_every > 0 ? (r.frames + r.eval_every - 1) / r.eval_every : 1;
  if (fs::exists(d / "eval.csv")) r.evals = read_evals((d / "eval.csv").string());
  read_distributions(d, r, r.config.count("shift") && !r.config["shift"].empty());
  const int64_t n = int64_t(r.evals.frame.size());
  const std::string count = std::to_string(n) + " of " + std::to_string(r.expected_evals) + " evaluations";
  if (fs::exists(d / "FAILED")) {
    r.state = State::Failed;
    std::string why = read_file((d / "FAILED").string());
    why = why.substr(0, why.find('\n'));
    r.reason = "FAILED marker" + (why.empty() ? std::string() : ": " + why) + " (" + count + ")";
  } else if (!fs::exists(d / "DONE") && !finished_alone(d, r.frames)) {
    r.state = State::Incomplete;
    r.reason = "no DONE marker (running, interrupted or pending), " + count;
  } else if (n < r.expected_evals) {
    r.state = State::Failed;
    r.reason = "DONE but only " + count;
  } else {
    r.state = State::Done;
  }
  return r;
}

std::string pct(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f", 100 * v);
  return buf;
}

std::string join_pct(const std::vector<double>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) {
    if (i) s += ' ';
    s += pct(v[i]);
  }
  return s.empty() ? "-" : s;
}

std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

// FNV-1a: a bootstrap stream per (agent, split), so an agent's interval does not depend on which
// other agents are in the report.
uint64_t fnv1a(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

struct Aggregate {
  std::string group;
  bool test = true;
  size_t runs = 0, tasks = 0, values = 0;
  double mean = 0, median = 0, iqm = 0;
  stats::Interval ci;
};

// Mean +- standard error over runs at each evaluation frame of the EWMA-smoothed curves.
struct Curve {
  std::vector<double> x, y, lo, hi;
  size_t seeds = 0;
};
// `values(run)` is the curve of one run (one value per evaluation).
template <typename Values>
Curve mean_curve(const std::vector<const Run*>& runs, Values values, double alpha) {
  std::map<double, std::vector<double>> at;
  for (const Run* r : runs) {
    const std::vector<double> s = ewma(values(*r), alpha);
    for (size_t i = 0; i < s.size(); ++i) at[r->evals.frame[i]].push_back(s[i]);
  }
  Curve c;
  c.seeds = runs.size();
  for (const auto& [frame, ys] : at) {
    const double m = stats::mean(ys), se = stats::standard_error(ys);
    c.x.push_back(frame);
    c.y.push_back(m);
    c.lo.push_back(m - se);
    c.hi.push_back(m + se);
  }
  return c;
}

std::string file_safe(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.') ? c : '_';
  return o;
}

// The paper's Figure 5 (and its DrQ/DAgger cube figure) for one task:family: success vs frames of
// the train distribution and of each test distribution (one colour each, the same in every
// panel), one panel per agent side by side (the paper overlays h solid and 3 dashed in one panel;
// with up to 8 distributions and their bands that is unreadable), mean +- standard error over
// seeds of the EWMA-smoothed curves.
void write_distribution_figure(const std::string& out, const std::vector<std::string>& exts, const std::string& task,
                               const std::vector<const Run*>& in_task, const std::vector<std::string>& groups,
                               double alpha) {
  const Run& first = *in_task.front();
  std::vector<std::string> dists = {"train"};
  std::vector<uint8_t> ood = {0};
  for (size_t k = 0; k < first.dist_names.size(); ++k) {
    dists.push_back(first.dist_names[k]);
    ood.push_back(first.dist_ood[k]);
  }
  Figure fig;
  size_t min_seeds = SIZE_MAX, max_seeds = 0;
  for (const std::string& g : groups) {
    std::vector<const Run*> rs;
    for (const Run* r : in_task) {
      if (r->group == g && r->dist_names == first.dist_names) rs.push_back(r);
    }
    if (rs.empty()) continue;
    PlotPanel p;
    p.title = g;
    p.x_label = rs.front()->config.count("learner") && rs.front()->config.at("learner") == "dagger" ? "epochs" : "frames";
    p.y_label = "success";
    p.y_percent = true;
    for (size_t k = 0; k < dists.size(); ++k) {
      const Curve c = mean_curve(
          rs, [k](const Run& r) -> const std::vector<double>& { return k == 0 ? r.dist_train : r.dist_test[k - 1]; },
          alpha);
      min_seeds = std::min(min_seeds, c.seeds);
      max_seeds = std::max(max_seeds, c.seeds);
      const std::string label = dists[k] + (k > 0 && !ood[k] ? " (train set)" : "");
      PlotSeries s(label, c.x, c.y, palette_colour(k));
      s.dashed = k > 0 && !ood[k];
      s.markers = false;
      if (c.seeds > 1) {
        s.band_lo = c.lo;
        s.band_hi = c.hi;
      }
      p.series.push_back(std::move(s));
    }
    fig.panels.push_back(std::move(p));
  }
  fig.width = 280 + 480 * int(fig.panels.size());
  fig.height = 480;
  char alpha_text[32];
  std::snprintf(alpha_text, sizeof(alpha_text), "%g", alpha);
  const std::string seeds = min_seeds == max_seeds ? std::to_string(min_seeds) : std::to_string(min_seeds) + "-" + std::to_string(max_seeds);
  fig.title = task + ": mean " + (max_seeds > 1 ? "\u00b1 standard error " : "") + "over " + seeds + " seed" +
              (max_seeds > 1 ? "s" : "") + ", EWMA \u03b1 = " + alpha_text;
  for (const std::string& ext : exts) write_figure((fs::path(out) / ("distributions_" + file_safe(task) + ext)).string(), fig);
}

// Table 1's values of one cube run (a shift family with several test distributions), see the
// header comment: pool=mean (each_distribution false) gives one value per run, the mean of the
// top `top` per-evaluation means over the out-of-distribution test distributions (the paper's
// DAgger median 61.1 % is such a value: 220 successes of 3 x 6 x 20 episodes); pool=each gives the
// top `top` of every out-of-distribution test distribution, all pooled. Train success follows the
// same way: one value per run (the mean of its top `top`) or its top `top`.
void pool_shifted_run(std::vector<double>& top_test, std::vector<double>& top_train,
                      const std::vector<std::vector<double>>& dist_test, const std::vector<uint8_t>& dist_ood,
                      const std::vector<double>& train, size_t top, bool each_distribution) {
  top_test.clear();
  if (each_distribution) {
    for (size_t k = 0; k < dist_test.size(); ++k) {
      if (!dist_ood[k]) continue;
      const std::vector<double> t = stats::top_k(dist_test[k], top);
      top_test.insert(top_test.end(), t.begin(), t.end());
    }
    top_train = stats::top_k(train, top);
    return;
  }
  size_t n_ood = 0;
  for (uint8_t o : dist_ood) n_ood += o;
  std::vector<double> per_eval(train.size(), 0.0);
  for (size_t k = 0; k < dist_test.size(); ++k) {
    if (!dist_ood[k]) continue;
    for (size_t i = 0; i < per_eval.size(); ++i) per_eval[i] += dist_test[k][i] / double(n_ood);
  }
  top_test = {stats::mean(stats::top_k(per_eval, top))};
  top_train = {stats::mean(stats::top_k(train, top))};
}

void pool_shifted_run(Run& r, size_t top, bool each_distribution) {
  pool_shifted_run(r.top_test, r.top_train, r.dist_test, r.dist_ood, r.evals.train, top, each_distribution);
}

int run(const Args& a) {
  const std::string dir = a.get_string("dir"), runs_arg = a.get_string("runs");
  if (dir.empty() == runs_arg.empty()) throw ArgError("dir", "give exactly one of dir=SWEEP_DIR or runs=DIR,DIR,...");
  // The run directories, checked before anything is read or written.
  std::vector<std::string> dirs;
  std::string source;
  if (!dir.empty()) {
    const fs::path runs_dir = fs::path(dir) / "runs";
    if (!fs::is_directory(runs_dir)) throw ArgError("dir", dir + " has no runs/ directory (not a sweep directory)");
    std::vector<std::pair<std::string, std::string>> found;  // (sort key, path)
    for (const auto& e : fs::directory_iterator(runs_dir)) {
      if (!e.is_directory()) continue;
      const std::string name = e.path().filename().string();
      int64_t index = 0;
      // Numeric run indices in numeric order, anything else after them by name.
      const std::string key = parse_int(name, index) && index >= 0 ? std::string(20 - std::min<size_t>(20, name.size()), '0') + name : "~" + name;
      found.push_back({key, e.path().string()});
    }
    std::sort(found.begin(), found.end());
    for (const auto& f : found) dirs.push_back(f.second);
    if (dirs.empty()) throw ArgError("dir", runs_dir.string() + " holds no run directories");
    source = "sweep " + dir + " (" + std::to_string(dirs.size()) + " run directories under runs/)";
  } else {
    for (const std::string& d : split(runs_arg, ',')) {
      if (d.empty()) continue;
      if (!fs::is_directory(d)) throw ArgError("runs", d + " is not a directory");
      dirs.push_back(d);
    }
    if (dirs.empty()) throw ArgError("runs", "no run directories given");
    source = std::to_string(dirs.size()) + " run directories given with runs=";
  }
  std::string out = a.get_string("out");
  if (out.empty()) out = dir.empty() ? "report" : (fs::path(dir) / "report").string();
  const size_t top = static_cast<size_t>(a.get_int("top"));
  const int64_t reps = a.get_int("reps");
  const double level = a.get_float("level"), smooth = a.get_float("smooth");
  // EWMA alpha per figure: smooth= if given, else the paper's for the figure's learner (0.6 for
  // DrQ's cube curves, 0.3 for DAC's, FACTS.md's 0.5 for DrQ-v2 and the rest).
  auto figure_alpha = [smooth](const std::vector<const Run*>& rs) {
    if (smooth > 0) return smooth;
    std::set<std::string> learners;
    for (const Run* r : rs) learners.insert(r->config.count("learner") ? r->config.at("learner") : "drqv2");
    if (learners.size() == 1 && *learners.begin() == "drq") return 0.6;
    if (learners.size() == 1 && *learners.begin() == "dac") return 0.3;
    return 0.5;
  };
  const uint64_t boot_seed = static_cast<uint64_t>(a.get_int("seed"));
  const bool by_value = a.get_string("unit") == "value";
  const bool pool_each = a.get_string("pool") == "each";
  // metric=validation: every value the report pools is the validation distribution's (a run
  // trained with validation=1), in place of the test distribution's: a tuning report.
  const bool validation = a.get_string("metric") == "validation";
  const bool include_incomplete = a.get_bool("include_incomplete");
  const std::string format = a.get_string("format");
  std::vector<std::string> exts;
  if (format != "svg") exts.push_back(".png");
  if (format != "png") exts.push_back(".svg");

  std::vector<Run> runs;
  for (const std::string& d : dirs) runs.push_back(read_run(d));
  if (validation) {
    for (Run& r : runs) {
      if (r.config.empty() || r.evals.frame.empty()) continue;
      size_t k = r.dist_names.size();
      for (size_t i = 0; i < r.dist_names.size(); ++i) {
        if (r.dist_names[i] == "validation") k = i;
      }
      if (k == r.dist_names.size()) {
        throw ArgError("metric", r.dir + " has no validation evaluations (train it with validation=1)");
      }
      r.evals.test = r.dist_test[k];
      r.dist_names.clear(), r.dist_test.clear(), r.dist_ood.clear(), r.dist_train.clear(), r.ood_mean.clear();
    }
  }

  // Groups: the agent, plus every other train key that differs between runs (e.g. lr in a sweep
  // over it), so that different configurations are never pooled as one agent.
  const std::set<std::string> not_config = {"task", "shift", "seed", "agent", "run_dir", "resume", "threads", "halt_at", "frames"};
  std::set<std::string> varying;
  {
    std::map<std::string, std::set<std::string>> values;
    for (const Run& r : runs) {
      for (const auto& [k, v] : r.config) values[k].insert(v);
    }
    for (const auto& [k, vs] : values) {
      if (!not_config.count(k) && vs.size() > 1) varying.insert(k);
    }
  }
  for (Run& r : runs) {
    if (r.config.empty()) continue;
    r.group = r.agent;
    for (const std::string& k : varying) r.group += " " + k + "=" + (r.config.count(k) ? r.config.at(k) : "?");
    r.used = r.state == State::Done || (include_incomplete && r.state == State::Incomplete && !r.evals.frame.empty());
    if (r.used && !r.dist_test.empty()) {
      pool_shifted_run(r, top, pool_each);
    } else if (r.used) {
      r.top_test = stats::top_k(r.evals.test, top);
      r.top_train = stats::top_k(r.evals.train, top);
    }
  }
  // The same (group, task, seed) twice would count one configuration twice.
  {
    std::map<std::string, std::string> seen;
    for (const Run& r : runs) {
      if (!r.used) continue;
      const std::string key = r.group + " | " + r.task + " | seed " + std::to_string(r.seed);
      if (seen.count(key)) {
        throw ArgError(dir.empty() ? "runs" : "dir", seen[key] + " and " + r.dir + " are both " + key);
      }
      seen[key] = r.dir;
    }
  }
  std::vector<std::string> groups, tasks;
  for (const Run& r : runs) {
    if (!r.used) continue;
    if (std::find(groups.begin(), groups.end(), r.group) == groups.end()) groups.push_back(r.group);
    if (std::find(tasks.begin(), tasks.end(), r.task) == tasks.end()) tasks.push_back(r.task);
  }
  std::vector<const Run*> not_used;
  for (const Run& r : runs) {
    if (!r.used) not_used.push_back(&r);
  }
  if (groups.empty()) {
    throw Error("none of the " + std::to_string(runs.size()) + " runs is finished (" + std::to_string(not_used.size()) +
                " not done; e.g. " + not_used.front()->dir + ": " + not_used.front()->reason +
                "); include_incomplete=1 uses unfinished runs with at least one evaluation");
  }

  // The statistics.
  std::vector<Aggregate> aggs;
  std::vector<std::string> notes;
  for (const std::string& g : groups) {
    for (const bool test : {true, false}) {
      Aggregate ag;
      ag.group = g;
      ag.test = test;
      std::vector<double> pooled;
      std::vector<stats::Stratum> strata;
      std::set<std::string> group_tasks;
      for (const std::string& t : tasks) {
        stats::Stratum s;
        for (const Run& r : runs) {
          if (!r.used || r.group != g || r.task != t) continue;
          const std::vector<double>& v = test ? r.top_test : r.top_train;
          pooled.insert(pooled.end(), v.begin(), v.end());
          if (by_value) {
            for (double x : v) s.push_back({x});
          } else {
            s.push_back(v);
          }
          ag.runs += 1;
        }
        if (!s.empty()) {
          strata.push_back(std::move(s));
          group_tasks.insert(t);
        }
      }
      ag.tasks = strata.size();
      size_t single = 0;
      for (const stats::Stratum& st : strata) single += st.size() == 1;
      if (test && single > 0) {
        notes.push_back("`" + g + "` has " + std::to_string(single) + " task(s) with a single bootstrap unit: " +
                        "resampling cannot vary those, so the interval understates the uncertainty " +
                        "(it is zero-width with one run per task and unit=run).");
      }
      ag.values = pooled.size();
      ag.mean = stats::mean(pooled);
      ag.median = stats::median(pooled);
      ag.iqm = stats::iqm(pooled);
      ag.ci = stats::stratified_bootstrap(strata, stats::Statistic::Iqm, reps, level, boot_seed,
                                          fnv1a(g + (test ? "\ntest" : "\ntrain")));
      if (test && group_tasks.size() != tasks.size()) {
        notes.push_back("`" + g + "` has runs on " + std::to_string(group_tasks.size()) + " of the " +
                        std::to_string(tasks.size()) + " tasks: its numbers are not comparable with the others'.");
      }
      aggs.push_back(ag);
    }
  }
  for (const Run& r : runs) {
    if (r.used && (r.evals.frame.size() < top)) {
      notes.push_back("`" + r.dir + "` has " + std::to_string(r.evals.frame.size()) + " evaluations, fewer than top=" +
                      std::to_string(top) + ": all of them are used.");
    }
  }

  // Everything is read and computed: now write. Figures first, the tables last.
  fs::create_directories(out);
  std::vector<std::string> figures;
  for (const std::string& t : tasks) {
    std::vector<const Run*> in_task;
    for (const Run& r : runs) {
      if (r.used && r.task == t) in_task.push_back(&r);
    }
    const double alpha_t = figure_alpha(in_task);
    Figure fig;
    fig.width = 1100;
    fig.height = 440;
    size_t min_seeds = SIZE_MAX, max_seeds = 0;
    for (const bool test : {false, true}) {
      PlotPanel p;
      p.title = test ? "test layouts" : "train layouts";
      p.x_label = "frames";
      p.y_label = test ? "test success" : "train success";
      p.y_percent = true;
      for (size_t gi = 0; gi < groups.size(); ++gi) {
        std::vector<const Run*> rs;
        for (const Run& r : runs) {
          if (r.used && r.group == groups[gi] && r.task == t) rs.push_back(&r);
        }
        if (rs.empty()) continue;
        // A cube run's test curve is Table 1's value per evaluation (the mean over the
        // out-of-distribution tests; eval.csv's test_success of older runs also averaged the mix).
        const Curve c = mean_curve(
            rs,
            [test](const Run& r) -> const std::vector<double>& {
              return !test ? r.evals.train : r.ood_mean.empty() ? r.evals.test : r.ood_mean;
            },
            alpha_t);
        min_seeds = std::min(min_seeds, c.seeds);
        max_seeds = std::max(max_seeds, c.seeds);
        PlotSeries s(groups[gi], c.x, c.y, palette_colour(gi));
        if (c.seeds > 1) {
          s.band_lo = c.lo;
          s.band_hi = c.hi;
        }
        p.series.push_back(std::move(s));
      }
      fig.panels.push_back(std::move(p));
    }
    char alpha_text[32];
    std::snprintf(alpha_text, sizeof(alpha_text), "%g", alpha_t);
    const std::string seeds = min_seeds == max_seeds ? std::to_string(min_seeds) : std::to_string(min_seeds) + "-" + std::to_string(max_seeds);
    fig.title = t + ": mean " + (max_seeds > 1 ? "\u00b1 standard error " : "") + "over " + seeds + " seed" +
                (max_seeds > 1 ? "s" : "") + ", EWMA \u03b1 = " + alpha_text;
    for (const std::string& ext : exts) write_figure((fs::path(out) / ("curves_" + file_safe(t) + ext)).string(), fig);
    figures.push_back("curves_" + file_safe(t));
    if (!in_task.front()->dist_test.empty()) {
      write_distribution_figure(out, exts, t, in_task, groups, alpha_t);
      figures.push_back("distributions_" + file_safe(t));
    }
  }
  {
    IntervalFigure fig;
    fig.width = 1000;
    fig.height = std::max(220, 90 + 45 * int(groups.size()));
    char level_text[32];
    std::snprintf(level_text, sizeof(level_text), "%g", 100 * level);
    fig.title = std::string("IQM of the top-") + std::to_string(top) + " success rates with " + level_text +
                "% stratified-bootstrap intervals";
    for (const bool test : {true, false}) {
      IntervalPanel p;
      p.title = test ? "test success" : "train success";
      p.x_label = "IQM";
      p.x_percent = true;
      p.x_min = -0.02;  // an IQM of 0 % or 100 % clear of the frame
      p.x_max = 1.02;
      for (size_t gi = 0; gi < groups.size(); ++gi) {
        for (const Aggregate& ag : aggs) {
          if (ag.group == groups[gi] && ag.test == test) {
            p.rows.push_back({groups[gi], ag.iqm, ag.ci.lo, ag.ci.hi, palette_colour(gi)});
          }
        }
      }
      fig.panels.push_back(std::move(p));
    }
    for (const std::string& ext : exts) write_interval_figure((fs::path(out) / ("aggregate_iqm" + ext)).string(), fig);
  }

  // report.csv: one row per agent and split (fractions, full precision).
  const std::string unit_name = by_value ? "value" : "run";
  {
    std::string csv = "agent,split,runs,tasks,values,mean,median,iqm,iqm_ci_lo,iqm_ci_hi,level,reps,unit,seed,top\n";
    for (const Aggregate& ag : aggs) {
      csv += "\"" + ag.group + "\"," + (ag.test ? "test," : "train,") + std::to_string(ag.runs) + "," +
             std::to_string(ag.tasks) + "," + std::to_string(ag.values) + "," + num(ag.mean) + "," + num(ag.median) + "," +
             num(ag.iqm) + "," + num(ag.ci.lo) + "," + num(ag.ci.hi) + "," + num(level) + "," + std::to_string(reps) + "," +
             unit_name + "," + std::to_string(boot_seed) + "," + std::to_string(top) + "\n";
    }
    write_file_atomic((fs::path(out) / "report.csv").string(), csv);
  }
  // runs.csv: every run, used or not.
  {
    std::string csv = "dir,task,agent,group,seed,state,used,evals,expected_evals,top_test,top_train,reason\n";
    auto values = [](const std::vector<double>& v) {
      std::string s;
      for (size_t i = 0; i < v.size(); ++i) {
        if (i) s += ';';
        s += num(v[i]);
      }
      return s;
    };
    for (const Run& r : runs) {
      csv += "\"" + r.dir + "\"," + r.task + ",\"" + r.agent + "\",\"" + r.group + "\"," +
             (r.config.empty() ? std::string() : std::to_string(r.seed)) + "," + state_name(r.state) + "," +
             (r.used ? "1" : "0") + "," + std::to_string(r.evals.frame.size()) + "," +
             std::to_string(r.expected_evals) + "," + values(r.top_test) + "," + values(r.top_train) + ",\"" + r.reason +
             "\"\n";
    }
    write_file_atomic((fs::path(out) / "runs.csv").string(), csv);
  }

  // report.md.
  size_t n_done = 0, n_incomplete = 0, n_failed = 0, n_not_started = 0, n_used = 0;
  for (const Run& r : runs) {
    n_done += r.state == State::Done;
    n_incomplete += r.state == State::Incomplete;
    n_failed += r.state == State::Failed;
    n_not_started += r.state == State::NotStarted;
    n_used += r.used;
  }
  char level_text[32];
  std::snprintf(level_text, sizeof(level_text), "%g", 100 * level);
  std::string md = "# Study report\n\n";
  md += "From " + source + ": " + std::to_string(runs.size()) + " runs, " + std::to_string(n_done) + " done, " +
        std::to_string(n_incomplete) + " incomplete, " + std::to_string(n_failed) + " failed, " +
        std::to_string(n_not_started) + " not started; **" + std::to_string(n_used) + " used** below" +
        (include_incomplete ? " (include_incomplete=1: unfinished runs with evaluations count)" : "") + ".\n\n";
  md += "Protocol (FACTS.md §6, rliable): per run the " + std::to_string(top) +
        " highest success rates over its evaluations (a run with a shift family, the cube suite: " +
        (pool_each ? "pool=each: the top " + std::to_string(top) +
                         " of each out-of-distribution test distribution on its own, all of them pooled"
                   : "pool=mean, the paper's Table 1: one value per evaluation, the mean over the family's "
                     "out-of-distribution test distributions, and per run the mean of its top " + std::to_string(top) +
                     " (one value per run)") +
        "; a test distribution that is the family's training set, distractors-mix, is shown but never pooled; "
        "the task and family are one stratum); per agent these values are pooled over tasks and seeds, "
        "and the mean, median and IQM of the pooled values are given in %. IQM = scipy.stats.trim_mean(x, 0.25): "
        "int(n/4) values cut from each end, the rest averaged with equal weights. "
        "The interval is the " + std::string(level_text) + "% percentile stratified bootstrap of the IQM: " +
        std::to_string(reps) + " resamples, each task's " +
        (by_value ? "top-" + std::to_string(top) + " values resampled one by one (unit=value)"
                  : "runs resampled with their " + std::to_string(top) + " values together (unit=run)") +
        ", with replacement, independently per task; bootstrap seed=" + std::to_string(boot_seed) + ".\n\n";
  auto table = [&](bool test) {
    std::string s = "| agent | runs | tasks | mean | median | IQM [" + std::string(level_text) + "% CI] |\n|---|---|---|---|---|---|\n";
    for (const Aggregate& ag : aggs) {
      if (ag.test != test) continue;
      s += "| " + ag.group + " | " + std::to_string(ag.runs) + " | " + std::to_string(ag.tasks) + " | " + pct(ag.mean) + " | " +
           pct(ag.median) + " | " + pct(ag.iqm) + " [" + pct(ag.ci.lo) + ", " + pct(ag.ci.hi) + "] |\n";
    }
    return s;
  };
  md += validation ? "## Validation success (%) (metric=validation: the validation layouts in place of the test layouts)\n\n" + table(true) + "\n"
                    : "## Test success (%), the layout of the paper's Table 2\n\n" + table(true) + "\n";
  md += "## Train success (%)\n\n" + table(false) + "\n";
  // Per task: the mean over runs of their top-k test values.
  md += "## Test success per task (%, mean of the runs' pooled top-" + std::to_string(top) + " values; runs in brackets)\n\n| agent |";
  for (const std::string& t : tasks) md += " " + t + " |";
  md += "\n|---|";
  for (size_t i = 0; i < tasks.size(); ++i) md += "---|";
  md += "\n";
  for (const std::string& g : groups) {
    md += "| " + g + " |";
    for (const std::string& t : tasks) {
      std::vector<double> v;
      size_t n = 0;
      for (const Run& r : runs) {
        if (r.used && r.group == g && r.task == t) v.insert(v.end(), r.top_test.begin(), r.top_test.end()), ++n;
      }
      md += v.empty() ? " - |" : " " + pct(stats::mean(v)) + " (" + std::to_string(n) + ") |";
    }
    md += "\n";
  }
  md += "\n";
  // Per test distribution (runs with several, the cube suite's): Table 1's values before pooling.
  {
    std::vector<std::pair<std::string, std::string>> cols;  // (task, distribution)
    for (const Run& r : runs) {
      if (!r.used) continue;
      for (const std::string& n : r.dist_names) {
        if (std::find(cols.begin(), cols.end(), std::make_pair(r.task, n)) == cols.end()) cols.push_back({r.task, n});
      }
    }
    if (!cols.empty()) {
      md += "## Test success per distribution (%, mean of the runs' top-" + std::to_string(top) +
            " values of that distribution; runs in brackets)\n\n| agent |";
      for (const auto& c : cols) {
        bool in_dist = false;
        for (const Run& r : runs) {
          if (!r.used || r.task != c.first) continue;
          for (size_t k = 0; k < r.dist_names.size(); ++k) in_dist = in_dist || (r.dist_names[k] == c.second && !r.dist_ood[k]);
        }
        md += " " + c.first + " " + c.second + (in_dist ? " (train set, not pooled)" : "") + " |";
      }
      md += "\n|---|";
      for (size_t i = 0; i < cols.size(); ++i) md += "---|";
      md += "\n";
      for (const std::string& g : groups) {
        md += "| " + g + " |";
        for (const auto& c : cols) {
          std::vector<double> v;
          size_t n = 0;
          for (const Run& r : runs) {
            if (!r.used || r.group != g || r.task != c.first) continue;
            for (size_t k = 0; k < r.dist_names.size(); ++k) {
              if (r.dist_names[k] != c.second) continue;
              const std::vector<double> t = stats::top_k(r.dist_test[k], top);
              v.insert(v.end(), t.begin(), t.end());
              ++n;
            }
          }
          md += v.empty() ? " - |" : " " + pct(stats::mean(v)) + " (" + std::to_string(n) + ") |";
        }
        md += "\n";
      }
      md += "\n";
    }
  }
  if (!notes.empty()) {
    md += "## Notes\n\n";
    for (const std::string& n : notes) md += "- " + n + "\n";
    md += "\n";
  }
  md += "## Runs not used (" + std::to_string(not_used.size()) + ")\n\n";
  if (not_used.empty()) {
    md += "None: every run is finished.\n\n";
  } else {
    md += "| run | task | agent | seed | state | why |\n|---|---|---|---|---|---|\n";
    for (const Run* r : not_used) {
      md += "| " + r->dir + " | " + (r->task.empty() ? "-" : r->task) + " | " + (r->group.empty() ? "-" : r->group) + " | " +
            (r->config.empty() ? "-" : std::to_string(r->seed)) + " | " + state_name(r->state) + " | " + r->reason + " |\n";
    }
    md += "\n";
  }
  const std::string ext0 = exts.front();
  md += "## Figures\n\n![IQM with intervals](aggregate_iqm" + ext0 + ")\n\n";
  for (const std::string& f : figures) md += "![" + f + "](" + f + ext0 + ")\n\n";
  md += "## Runs used (" + std::to_string(n_used) + ")\n\n| run | task | agent | seed | evaluations | top-" +
        std::to_string(top) + " test % | top-" + std::to_string(top) + " train % |\n|---|---|---|---|---|---|---|\n";
  for (const Run& r : runs) {
    if (!r.used) continue;
    md += "| " + r.dir + " | " + r.task + " | " + r.group + " | " + std::to_string(r.seed) + " | " +
          std::to_string(r.evals.frame.size()) + " | " + join_pct(r.top_test) + " | " + join_pct(r.top_train) + " |\n";
  }
  write_file_atomic((fs::path(out) / "report.md").string(), md);

  // The tables on stdout: what a person running a study wants to see at the end.
  std::printf("%s", md.substr(0, md.find("## Figures")).c_str());
  std::printf("wrote %s/report.md, report.csv, runs.csv, aggregate_iqm%s and %zu learning-curve figure(s)\n", out.c_str(),
              ext0.c_str(), figures.size());
  return 0;
}

}  // namespace

Command command_report() {
  return {"report", "a study's runs as the paper's table (mean / median / IQM [CI]) and figures",
          [] {
            return Args("report",
                        "Aggregates finished `hands train` runs as in the paper (FACTS.md §6): per run the top\n"
                        "test and train success rates, per agent pooled over tasks and seeds the mean, median, IQM\n"
                        "and a stratified-bootstrap interval of the IQM. Writes report.md, report.csv, runs.csv,\n"
                        "aggregate_iqm.png and curves_<task>.png. Unfinished and failed runs are listed, not used.",
                        {ArgSpec::string("dir", "", "a sweep directory: uses every run in DIR/runs/*/"),
                         ArgSpec::string("runs", "", "or comma-separated run directories"),
                         ArgSpec::string("out", "", "output directory (default DIR/report, or ./report with runs=)"),
                         ArgSpec::integer("top", 3, 1, 1000, "highest evaluations per run that count"),
                         ArgSpec::integer("reps", 50000, 1, 10000000, "bootstrap resamples"),
                         ArgSpec::real("level", 0.95, 0.5, 0.999, "interval coverage"),
                         ArgSpec::integer("seed", 0, 0, INT64_MAX, "bootstrap seed"),
                         ArgSpec::choice("pool", "mean", {"mean", "each"},
                                         "cube runs (a shift family): mean = one value per evaluation, the mean over "
                                         "the family's out-of-distribution tests, and per run the mean of its top "
                                         "values (Table 1); each = the top values of every test distribution, pooled"),
                         ArgSpec::choice("metric", "test", {"test", "validation"},
                                         "what the test columns pool: the test layouts, or the validation ones of "
                                         "runs trained with validation=1 (tuning, as the paper tuned beta_3)"),
                         ArgSpec::choice("unit", "run", {"run", "value"},
                                         "bootstrap unit within a task: run (its top values travel together) "
                                         "or value (each top value on its own)"),
                         ArgSpec::boolean("include_incomplete", false,
                                          "also use unfinished runs that have evaluations"),
                         ArgSpec::real("smooth", 0, 0, 1.0,
                                       "EWMA alpha of the learning curves (1: raw; 0: per figure, the paper's for "
                                       "its learner: drq 0.6, dac 0.3, others 0.5)"),
                         ArgSpec::choice("format", "png", {"png", "svg", "both"}, "figure format")});
          },
          run};
}

}  // namespace hands::tools
