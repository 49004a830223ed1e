// `hands perf run` and `hands perf compare`: the headline suite (tools/perf_suite.hpp) to a
// Google-Benchmark-style JSON file with the machine it ran on, and the gate's decision between two
// sets of such files (tools/perf_stats.hpp). tools/perf-gate.sh drives both for two revisions.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <unistd.h>

#include "core/error.hpp"
#include "core/files.hpp"
#include "core/timer.hpp"
#include "learn/kernels/kernels.hpp"
#include "render/context.hpp"
#include "tools/commands.hpp"
#include "tools/perf_stats.hpp"
#include "tools/perf_suite.hpp"

namespace hands::tools {

namespace {

using json = nlohmann::json;
namespace kn = hands::kernels;

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ' || s.back() == '\r')) s.pop_back();
  return s;
}

std::string shell(const std::string& command) {
  std::string out;
  if (FILE* p = ::popen(command.c_str(), "r")) {
    char buf[512];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
    ::pclose(p);
  }
  return trim(out);
}

std::string cpu_model() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("model name", 0) == 0) {
      const size_t colon = line.find(':');
      if (colon != std::string::npos) return trim(line.substr(colon + 2));
    }
  }
  return "unknown";
}

std::vector<double> load_average() {
  std::ifstream f("/proc/loadavg");
  double a = 0, b = 0, c = 0;
  f >> a >> b >> c;
  return {a, b, c};
}

std::string git_revision() {
  const std::string dir = HANDS_SOURCE_DIR;
  const std::string rev = shell("git -C '" + dir + "' rev-parse HEAD 2>/dev/null");
  if (rev.empty()) return "unknown";
  const std::string dirty = shell("git -C '" + dir + "' status --porcelain --untracked-files=no 2>/dev/null");
  return dirty.empty() ? rev : rev + "-dirty";
}

std::string env_or(const char* name, const std::string& def) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : def;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  char buf[64];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

Args run_args() {
  return Args("perf run",
              "Runs the headline performance suite (tools/perf_suite.hpp; README \"Gating a performance\n"
              "change\") `reps` times, interleaved (every repetition runs every selected benchmark once),\n"
              "and writes Google-Benchmark-style JSON (one iteration-type entry per benchmark and\n"
              "repetition) plus a \"machine\" block to `out`, atomically. HANDS_PERF_PLANT=name:fraction\n"
              "plants extra work in a benchmark (a test knob).",
              {ArgSpec::string("out", "", "output JSON file (required unless list=true)"),
               ArgSpec::integer("reps", 1, 1, 1000, "repetitions of the suite in this process"),
               ArgSpec::string("filter", "", "ECMAScript regex; only benchmarks whose name it matches (search)"),
               ArgSpec::string("rev", "", "revision to record (default: git rev-parse HEAD of the source tree)"),
               ArgSpec::boolean("list", false, "print the suite (name, raw and normalised units) and exit")});
}

int run(const Args& a) {
  const auto& suite = perf::headline_suite();
  if (a.get_bool("list")) {
    std::printf("%-24s %-12s %-44s %s\n", "benchmark", "raw", "normalised", "what");
    for (const auto& h : suite) {
      std::printf("%-24s %-12s %-44s %s\n", h.name.c_str(), h.rate_unit.c_str(), h.normalised_unit.c_str(),
                  h.what.c_str());
    }
    return 0;
  }
  const std::string out = a.get_string("out");
  if (out.empty()) throw ArgError("out", "required (the JSON file to write)");
  std::regex filter;
  try {
    filter = std::regex(a.get_string("filter"));
  } catch (const std::regex_error& e) {
    throw ArgError("filter", "'" + a.get_string("filter") + "' is not a valid regex: " + e.what());
  }
  std::vector<const perf::Headline*> selected;
  for (const auto& h : suite) {
    if (std::regex_search(h.name, filter)) selected.push_back(&h);
  }
  if (selected.empty()) throw ArgError("filter", "'" + a.get_string("filter") + "' selects no headline benchmark");
  const auto plants = perf::planted_slowdowns();
  const int reps = static_cast<int>(a.get_int("reps"));

  json machine = {{"cpu_model", cpu_model()},
                  {"num_cpus", std::thread::hardware_concurrency()},
                  {"dispatch_isa", kn::table().name},
                  {"HANDS_KERNELS", env_or("HANDS_KERNELS", "")},
                  {"LP_NUM_THREADS", env_or("LP_NUM_THREADS", "")},
                  {"llvmpipe_threads", render::llvmpipe_threads()},
                  {"threads", 2},
                  {"git_revision", a.get_string("rev").empty() ? git_revision() : a.get_string("rev")},
                  {"HANDS_PERF_PLANT", env_or("HANDS_PERF_PLANT", "")},
                  {"load_avg_start", load_average()}};
  json benchmarks = json::array();
  Stopwatch total;
  for (int rep = 0; rep < reps; ++rep) {
    for (size_t i = 0; i < selected.size(); ++i) {
      const perf::Headline& h = *selected[i];
      const auto planted = plants.find(h.name);
      const double plant = planted == plants.end() ? 0.0 : planted->second;
      perf::Result r;
      std::string why;
      Stopwatch wall;
      if (!h.run(plant, r, why)) {
        std::fprintf(stderr, "perf run: %s skipped: %s\n", h.name.c_str(), why.c_str());
        continue;
      }
      std::printf("rep %d/%d  %-24s %12.4g %-12s %10.4g %s  (%.1f s)\n", rep + 1, reps, h.name.c_str(), r.rate,
                  h.rate_unit.c_str(), r.normalised, h.normalised_unit.c_str(), wall.seconds());
      std::fflush(stdout);
      json b = {{"name", h.name},
                {"family_index", i},
                {"per_family_instance_index", 0},
                {"run_name", h.name},
                {"run_type", "iteration"},
                {"repetitions", reps},
                {"repetition_index", rep},
                {"threads", 1},
                {"iterations", r.iterations},
                {"real_time", r.seconds / double(r.iterations) * 1e3},
                {"cpu_time", r.cpu_seconds / double(r.iterations) * 1e3},
                {"time_unit", "ms"},
                {"rate", r.rate},
                {"rate_unit", h.rate_unit},
                {"normalised", r.normalised},
                {"normalised_unit", h.normalised_unit},
                {"calibration", r.calibration},
                {"calibration_unit", h.calibration_unit},
                {"wall_seconds", wall.seconds()},
                {"label", r.label}};
      if (plant > 0) b["planted_fraction"] = plant;
      for (const auto& [k, v] : r.counters) b[k] = v;
      benchmarks.push_back(b);
    }
  }
  machine["load_avg_end"] = load_average();
  machine["wall_seconds"] = total.seconds();
  char host[256] = "";
  ::gethostname(host, sizeof(host) - 1);
  const json doc = {{"context",
                     {{"date", utc_now()},
                      {"host_name", host},
                      {"executable", "hands perf run"},
                      {"num_cpus", std::thread::hardware_concurrency()},
                      {"load_avg", machine["load_avg_start"]},
                      {"library_build_type", "release"}}},
                    {"machine", machine},
                    {"benchmarks", benchmarks}};
  write_file_atomic(out, doc.dump(2) + "\n");
  std::printf("wrote %s (%zu entries, %.1f s)\n", out.c_str(), benchmarks.size(), total.seconds());
  return 0;
}

// ---- compare ----

struct Samples {
  std::vector<double> raw, norm;
  std::string rate_unit, norm_unit;
};
struct Side {
  std::map<std::string, Samples> by_name;
  std::vector<std::string> order;  // first appearance
  std::vector<json> machines;
};

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

Side load_side(const std::string& key, const std::string& files) {
  Side side;
  const auto paths = split_commas(files);
  if (paths.empty()) throw ArgError(key, "required (one JSON file of hands perf run, or several, comma-separated)");
  for (const auto& path : paths) {
    std::ifstream f(path);
    if (!f) throw ArgError(key, "cannot read '" + path + "'");
    json doc;
    try {
      doc = json::parse(f);
    } catch (const std::exception& e) {
      throw ArgError(key, "'" + path + "' is not JSON: " + e.what());
    }
    if (!doc.is_object() || !doc.contains("benchmarks") || !doc["benchmarks"].is_array()) {
      throw ArgError(key, "'" + path + "' has no \"benchmarks\" array (not a hands perf run file)");
    }
    if (doc.contains("machine")) side.machines.push_back(doc["machine"]);
    for (const auto& b : doc["benchmarks"]) {
      if (b.value("run_type", "iteration") != "iteration") continue;  // aggregates
      if (!b.contains("name") || !b.contains("rate") || !b["rate"].is_number()) {
        throw ArgError(key, "'" + path + "': an entry without name and numeric rate");
      }
      const std::string name = b["name"];
      const double rate = b["rate"];
      const double norm = b.value("normalised", std::nan(""));
      if (!std::isfinite(rate) || rate <= 0) throw ArgError(key, "'" + path + "': " + name + " has rate " + std::to_string(rate));
      auto [it, fresh] = side.by_name.try_emplace(name);
      if (fresh) side.order.push_back(name);
      it->second.raw.push_back(rate);
      if (std::isfinite(norm) && norm > 0) it->second.norm.push_back(norm);
      it->second.rate_unit = b.value("rate_unit", "");
      it->second.norm_unit = b.value("normalised_unit", "");
    }
  }
  if (side.order.empty()) throw ArgError(key, "no benchmark entries in '" + files + "'");
  return side;
}

Args compare_args() {
  return Args("perf compare",
              "Compares two sets of hands perf run results, per benchmark: median change of the raw and\n"
              "of the normalised figure, a two-sided Mann-Whitney U test over the repetitions (exact for\n"
              "<= 20 per side without ties, else the normal approximation with tie and continuity\n"
              "corrections) and a verdict: REGRESSION only if p < alpha AND the median of the deciding\n"
              "figure (`on`) is slower by more than `threshold`. Exit 1 on any regression, 0 otherwise,\n"
              "2 on bad input.",
              {ArgSpec::string("base", "", "base results: FILE.json or FILE,FILE,... (repetitions pooled)"),
               ArgSpec::string("cand", "", "candidate results, the same way"),
               ArgSpec::real("threshold", 0.05, 0.0, 10.0, "smallest relative slowdown that counts"),
               ArgSpec::real("alpha", 0.05, 1e-9, 0.5, "significance level of the U test"),
               ArgSpec::choice("on", "normalised", {"normalised", "raw"},
                               "figure the verdict uses (normalised falls back to raw where a benchmark has none)")});
}

std::string pct(double x) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%+.1f%%", 100.0 * x);
  return buf;
}

int compare(const Args& a) {
  const Side base = load_side("base", a.get_string("base"));
  const Side cand = load_side("cand", a.get_string("cand"));
  const double threshold = a.get_float("threshold"), alpha = a.get_float("alpha");
  const bool on_raw = a.get_string("on") == "raw";
  std::vector<std::string> missing;
  for (const auto& n : base.order) {
    if (!cand.by_name.count(n)) missing.push_back(n + " (only in base)");
  }
  for (const auto& n : cand.order) {
    if (!base.by_name.count(n)) missing.push_back(n + " (only in cand)");
  }
  if (!missing.empty()) {
    std::string list;
    for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
    throw ArgError("cand", "the two sides have different benchmarks: " + list);
  }
  for (const auto& n : base.order) {
    const size_t m = base.by_name.at(n).raw.size(), k = cand.by_name.at(n).raw.size();
    const double best = perf::min_p(static_cast<int>(m), static_cast<int>(k));
    if (!(best < alpha)) {
      char buf[256];
      std::snprintf(buf, sizeof(buf),
                    "too few repetitions: %s has %zu (base) and %zu (cand); the smallest two-sided p of the U "
                    "test is then %.3g, not below alpha %.3g (9+ per side recommended)",
                    n.c_str(), m, k, best, alpha);
      throw ArgError("base", buf);
    }
  }
  for (const auto& mb : base.machines) {
    for (const auto& mc : cand.machines) {
      if (mb.value("cpu_model", "") != mc.value("cpu_model", "")) {
        std::fprintf(stderr, "perf compare: warning: different CPUs (%s vs %s)\n",
                     mb.value("cpu_model", "").c_str(), mc.value("cpu_model", "").c_str());
      }
    }
  }
  std::printf("%-24s %5s %11s %11s %8s %9s %9s %8s %9s  %s\n", "benchmark", "n", "base raw", "cand raw", "raw", "base norm",
              "cand norm", "norm", "p", "verdict (on the * figure)");
  int regressions = 0, improvements = 0;
  double log_sum = 0;
  for (const auto& n : base.order) {
    const Samples& b = base.by_name.at(n);
    const Samples& c = cand.by_name.at(n);
    const bool has_norm = b.norm.size() == b.raw.size() && c.norm.size() == c.raw.size() && !b.norm.empty();
    const bool use_norm = has_norm && !on_raw;
    const double braw = perf::median(b.raw), craw = perf::median(c.raw);
    const double draw = craw / braw - 1;
    double bn = 0, cn = 0, dn = 0;
    if (has_norm) {
      bn = perf::median(b.norm);
      cn = perf::median(c.norm);
      dn = cn / bn - 1;
    }
    const auto& xs = use_norm ? b.norm : b.raw;
    const auto& ys = use_norm ? c.norm : c.raw;
    const perf::UTest u = perf::mann_whitney(xs, ys);
    const double change = use_norm ? dn : draw;
    const perf::Verdict v = perf::decide(u.p, change, alpha, threshold);
    regressions += v == perf::Verdict::regression;
    improvements += v == perf::Verdict::improvement;
    log_sum += std::log1p(change);
    char ns[16];
    std::snprintf(ns, sizeof(ns), "%zu/%zu", b.raw.size(), c.raw.size());
    std::printf("%-24s %5s %11.4g %11.4g %7s%s %9.4g %9.4g %7s%s %9.2g  %s%s\n", n.c_str(), ns, braw, craw,
                pct(draw).c_str(), use_norm ? " " : "*", bn, cn, has_norm ? pct(dn).c_str() : "-",
                use_norm ? "*" : " ", u.p, perf::verdict_name(v), u.exact ? "" : " (normal approx.)");
  }
  std::printf("%-24s geomean change of the deciding figures: %s over %zu benchmarks\n", "OVERALL",
              pct(std::expm1(log_sum / double(base.order.size()))).c_str(), base.order.size());
  std::printf("verdict: %s (%d regression%s, %d improvement%s; alpha %.3g, threshold %.3g)\n",
              regressions ? "REGRESSION" : "no regression", regressions, regressions == 1 ? "" : "s", improvements,
              improvements == 1 ? "" : "s", alpha, threshold);
  return regressions ? 1 : 0;
}

}  // namespace

Command command_perf_run() {
  return {"perf run", "run the headline performance suite into a JSON file (perf run --help)", run_args, run};
}

Command command_perf_compare() {
  return {"perf compare", "compare two perf run results: U test + threshold verdict, exit 1 on a regression",
          compare_args, compare};
}

}  // namespace hands::tools
