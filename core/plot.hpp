// Line plots as PNG, drawn by this project (no plotting library): axes with tick labels in a
// built-in 5x7 pixel font, one polyline per series, a legend. Enough for learning curves a
// person can read at a glance.
#pragma once
#include <array>
#include <string>
#include <vector>

namespace hands {

struct PlotSeries {
  std::string name;
  std::vector<double> x, y;
  std::array<uint8_t, 3> rgb{0, 0, 0};
};

struct PlotSpec {
  std::string title, x_label, y_label;
  double y_min = 0, y_max = 1;  // fixed y range (success rates: 0..1)
  bool y_auto = false;          // or fit the data
  bool y_percent = false;       // label y ticks as percentages
  int width = 640, height = 400;
};

// Writes the plot atomically. Series with fewer than one point are skipped.
void write_line_plot(const std::string& path, const PlotSpec& spec,
                     const std::vector<PlotSeries>& series);

// Exponentially weighted moving average: s_t = alpha * y_t + (1 - alpha) * s_{t-1}.
std::vector<double> ewma(const std::vector<double>& y, double alpha);

}  // namespace hands
