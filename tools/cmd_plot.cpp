// `hands plot runs=DIR,DIR,... out=FILE.png|.svg`: the evaluation curves of several runs in one
// figure, e.g. fp32 against bf16 or the agents of a sweep: one colour per run, train success
// solid and test success dashed, EWMA-smoothed as the runs' own plots.
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/plot.hpp"
#include "tools/commands.hpp"

namespace hands::tools {

namespace {

namespace fs = std::filesystem;

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  size_t at = 0;
  while (at <= s.size()) {
    const size_t end = s.find(',', at);
    const std::string item = s.substr(at, end == std::string::npos ? std::string::npos : end - at);
    if (!item.empty()) out.push_back(item);
    if (end == std::string::npos) break;
    at = end + 1;
  }
  return out;
}

int run(const Args& a) {
  const auto runs = split(a.get_string("runs"));
  if (runs.empty()) throw ArgError("runs", "required: comma-separated run directories");
  auto labels = split(a.get_string("labels"));
  if (!labels.empty() && labels.size() != runs.size()) {
    throw ArgError("labels", "gives " + std::to_string(labels.size()) + " labels for " +
                                 std::to_string(runs.size()) + " runs");
  }
  const std::string out = a.get_string("out");
  const std::string ext = fs::path(out).extension().string();
  if (ext != ".png" && ext != ".svg") throw ArgError("out", out + ": a figure must be a .png or .svg file");
  const std::string which = a.get_string("split");
  const double alpha = a.get_float("smooth");
  std::vector<PlotSeries> series;
  for (size_t i = 0; i < runs.size(); ++i) {
    const fs::path csv = fs::path(runs[i]) / "eval.csv";
    if (!fs::exists(csv)) throw ArgError("runs", "no eval.csv in " + runs[i]);
    const auto cols = read_csv_columns(csv.string());
    for (const char* c : {"frame", "train_success", "test_success"}) {
      if (!cols.count(c)) throw Error(csv.string() + ": no column '" + c + "'");
    }
    const std::string label = labels.empty() ? runs[i] : labels[i];
    const auto colour = palette_colour(i);
    if (which != "test") {
      series.push_back({label + " train", cols.at("frame"), ewma(cols.at("train_success"), alpha), colour});
    }
    if (which != "train") {
      PlotSeries s{label + " test", cols.at("frame"), ewma(cols.at("test_success"), alpha), colour};
      s.dashed = which == "both";  // same colour as the run's train curve, dashed
      series.push_back(std::move(s));
    }
    if (a.get_bool("episodes")) {
      // The training episodes' success as in the run's own learning_curves.png (EWMA 0.05),
      // in a lighter shade of the run's colour, without markers (one row per finished episode).
      const fs::path tcsv = fs::path(runs[i]) / "train.csv";
      if (!fs::exists(tcsv)) throw ArgError("episodes", "no train.csv in " + runs[i]);
      const auto tr = read_csv_columns(tcsv.string());
      if (!tr.count("frame") || !tr.count("success")) throw Error(tcsv.string() + ": no frame/success columns");
      auto light = colour;
      for (auto& v : light) v = static_cast<uint8_t>(v + (255 - v) * 11 / 20);
      PlotSeries s{label + " training episodes", tr.at("frame"), ewma(tr.at("success"), 0.05), light};
      s.markers = false;
      series.push_back(std::move(s));
    }
  }
  PlotSpec spec;
  spec.title = a.get_string("title");
  spec.x_label = "frames";
  spec.y_label = which == "both" ? "success (train solid, test dashed)" : which + " success";
  spec.y_percent = true;
  write_line_plot(a.get_string("out"), spec, series);
  std::printf("wrote %s: %zu runs\n", a.get_string("out").c_str(), runs.size());
  return 0;
}

}  // namespace

Command command_plot() {
  return {"plot", "the evaluation curves of several runs in one PNG or SVG",
          [] {
            return Args("plot",
                        "Draws the train/test success of several runs' eval.csv in one figure (PNG or SVG)\n"
                        "(e.g. runs=runs/a,runs/b labels=fp32,bf16).",
                        {ArgSpec::string("runs", "", "comma-separated run directories"),
                         ArgSpec::string("labels", "", "comma-separated legend names (default: the directories)"),
                         ArgSpec::choice("split", "both", {"train", "test", "both"}, "which layouts' success"),
                         ArgSpec::real("smooth", 1.0, 0.01, 1.0, "EWMA alpha (1: raw evaluations)"),
                         ArgSpec::boolean("episodes", false,
                                          "also each run's training-episode success (train.csv, EWMA 0.05)"),
                         ArgSpec::string("title", "", "plot title"),
                         ArgSpec::string("out", "runs/curves.png", "figure to write (.png or .svg)")});
          },
          run};
}

}  // namespace hands::tools
