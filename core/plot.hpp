// Figures through PLplot's cairo drivers (pngcairo, svgcairo): real fonts, axis labels, a
// legend placed outside the panels so it never covers the data. The format comes from the file
// name (.png or .svg); the file is written atomically. PLplot is not thread-safe, so figures are
// drawn one at a time (a process-wide lock).
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace hands {

struct PlotSeries {
  PlotSeries() = default;
  PlotSeries(std::string name_, std::vector<double> x_, std::vector<double> y_, std::array<uint8_t, 3> rgb_)
      : name(std::move(name_)), x(std::move(x_)), y(std::move(y_)), rgb(rgb_) {}
  std::string name;  // legend entry; series of one name across panels share one entry
  std::vector<double> x, y;
  std::array<uint8_t, 3> rgb{0, 0, 0};
  // Optional shaded band (e.g. mean +- standard error): empty, or one lo/hi per point.
  std::vector<double> band_lo, band_hi;
  bool dashed = false;
  bool markers = true;  // a point at every (x, y)
};

// One panel: axes, labels and its series.
struct PlotPanel {
  std::string title, x_label, y_label;
  double y_min = 0, y_max = 1;  // fixed y range (success rates: 0..1)
  bool y_auto = false;          // or fit the data (bands included)
  bool y_percent = false;       // label y ticks as percentages
  std::vector<PlotSeries> series;
};

struct Figure {
  std::string title;  // above all panels (may be empty)
  int width = 800, height = 450;
  std::vector<PlotPanel> panels;  // laid out left to right; the legend goes right of the last
};

// Writes the figure (.png or .svg). Throws hands::Error if the path has another extension, the
// cairo driver is not installed, or the file cannot be written. Series without points are skipped.
void write_figure(const std::string& path, const Figure& figure);

// One panel with its series (the common case).
struct PlotSpec {
  std::string title, x_label, y_label;
  double y_min = 0, y_max = 1;
  bool y_auto = false;
  bool y_percent = false;
  int width = 800, height = 450;
};
void write_line_plot(const std::string& path, const PlotSpec& spec,
                     const std::vector<PlotSeries>& series);

// A point estimate with its interval per row (rliable's aggregate figure): rows top to bottom in
// the given order, value on the x axis.
struct IntervalRow {
  std::string name;
  double value = 0, lo = 0, hi = 0;
  std::array<uint8_t, 3> rgb{0, 0, 0};
};
struct IntervalPanel {
  std::string title, x_label;
  double x_min = 0, x_max = 1;
  bool x_percent = false;
  std::vector<IntervalRow> rows;
};
struct IntervalFigure {
  std::string title;
  int width = 800, height = 360;
  std::vector<IntervalPanel> panels;  // side by side, sharing the row names on the left
};
void write_interval_figure(const std::string& path, const IntervalFigure& figure);

// Exponentially weighted moving average: s_t = alpha * y_t + (1 - alpha) * s_{t-1}.
std::vector<double> ewma(const std::vector<double>& y, double alpha);

// A qualitative palette (Tableau 10), colour i of it (cycling).
std::array<uint8_t, 3> palette_colour(size_t i);

}  // namespace hands
