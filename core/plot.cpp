#include "core/plot.hpp"

#include <fcntl.h>
#include <plplot.h>
#include <plstream.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <mutex>

#include "core/error.hpp"

// Exported by libplplot (declared in its internal plplotP.h): the driver directory PLplot will
// use: PLPLOT_DRV_DIR or the built-in one.
extern "C" char* plGetDrvDir(void);

namespace hands {

namespace {

// PLplot keeps global state (the stream table, the driver list): one figure at a time.
std::mutex g_plot_mutex;

constexpr std::array<std::array<uint8_t, 3>, 10> kTableau = {{{31, 119, 180},
                                                               {214, 39, 40},
                                                               {44, 160, 44},
                                                               {148, 103, 189},
                                                               {255, 127, 14},
                                                               {140, 86, 75},
                                                               {227, 119, 194},
                                                               {127, 127, 127},
                                                               {188, 189, 34},
                                                               {23, 190, 207}}};

// cmap0 slots: 0 background, 1 ink, 2 grid, then one opaque and one translucent per colour.
constexpr int kInk = 1, kGrid = 2, kFirstColour = 3;
constexpr double kDpi = 90, kCharMm = 3.8;

// PLplot's own fatal errors (after our checks, only an internal failure) end the process in
// plexit(); say that it was the plotter before it does, in one line.
int on_plplot_exit(const char* message) {
  std::fprintf(stderr, "hands: error: PLplot failed: %s\n", message);
  return 1;
}

std::string errno_text() { return std::strerror(errno); }

// The device for a file name, and a check that PLplot can load it: an unknown device would
// make plinit() prompt on stdin, a missing driver would abort the process.
std::string device_for(const std::string& path) {
  auto ends_with = [&](const char* ext) {
    const size_t n = std::strlen(ext);
    return path.size() > n && path.compare(path.size() - n, n, ext) == 0;
  };
  const std::string dev = ends_with(".png") ? "pngcairo" : ends_with(".svg") ? "svgcairo" : "";
  if (dev.empty()) throw Error(path + ": a figure must be a .png or .svg file");
  // PLplot finds its dynamic drivers through <drvdir>/*.driver_info (plplot-driver-cairo ships
  // cairo.driver_info and cairo.so); it ends the process if there are none, so look first.
  const char* dir_c = plGetDrvDir();  // not ours to free (a static or the environment's string)
  const std::string dir = dir_c ? dir_c : "";
  bool listed = false;
  {
    std::ifstream info(dir + "/cairo.driver_info");
    std::string line;
    while (std::getline(info, line)) listed = listed || line.rfind(dev + ":", 0) == 0;
  }
  if (listed && ::access((dir + "/cairo.so").c_str(), R_OK) == 0) return dev;
  throw Error(path + ": PLplot has no '" + dev + "' driver in " + dir + " (install Debian's plplot-driver-cairo" +
              (std::getenv("PLPLOT_DRV_DIR") ? "; PLPLOT_DRV_DIR is set" : "") + ")");
}

// PLplot text treats '#' as its escape character.
std::string escaped(const std::string& s) {
  std::string out;
  for (char c : s) {
    out += c;
    if (c == '#') out += '#';
  }
  return out;
}

struct AxisFormat {
  bool x_count = true;  // x: frame counts as 10k, 1.5M
  bool y_percent = false;
  bool y_count = false;
};

// Tick labels: percentages for success rates, k/M for frame counts.
void label_ticks(PLINT axis, PLFLT value, char* label, PLINT length, PLPointer data) {
  const AxisFormat& f = *static_cast<const AxisFormat*>(data);
  const bool percent = axis == PL_Y_AXIS ? f.y_percent : (axis == PL_X_AXIS && !f.x_count);
  const bool count = axis == PL_X_AXIS ? f.x_count : f.y_count;
  const size_t n = static_cast<size_t>(length);
  if (std::fabs(value) < 1e-12) value = 0;  // no "-0"
  if (percent) {
    std::snprintf(label, n, "%.0f%%", 100 * value);
  } else if (count && std::fabs(value) >= 1e6) {
    std::snprintf(label, n, "%.4gM", value / 1e6);
  } else if (count && std::fabs(value) >= 1e3) {
    std::snprintf(label, n, "%.4gk", value / 1e3);
  } else {
    std::snprintf(label, n, "%.4g", value);
  }
}

// A figure file being written: PLplot writes a temporary beside the target, which is synced and
// renamed over the target only when the stream has been closed.
class FigureFile {
 public:
  explicit FigureFile(const std::string& path) : path_(path), tmp_(path + ".tmp." + std::to_string(::getpid())) {
    device_ = device_for(path);
    // Checked here, because a file PLplot cannot open ends the process inside plinit().
    const int fd = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) throw Error(path + ": cannot create: " + errno_text());
    ::close(fd);
  }
  ~FigureFile() {
    if (!committed_) ::unlink(tmp_.c_str());
  }
  FigureFile(const FigureFile&) = delete;
  FigureFile& operator=(const FigureFile&) = delete;

  // A stream on the file, page of width x height pixels, white background and our colours.
  std::unique_ptr<plstream> open(int width, int height, int colours) {
    if (width < 64 || height < 64 || width > 16384 || height > 16384) {
      throw Error(path_ + ": figure size " + std::to_string(width) + "x" + std::to_string(height) +
                  " out of range");
    }
    plsexit(on_plplot_exit);
    auto pls = std::make_unique<plstream>();
    pls->sdev(device_.c_str());
    pls->sfnam(tmp_.c_str());
    // 90 dpi, so that a character height in mm is a fixed number of pixels whatever the page
    // size (PLplot's default height scales with the page).
    pls->spage(kDpi, kDpi, width, height, 0, 0);
    pls->scmap0n(kFirstColour + 2 * colours);
    pls->scolbg(255, 255, 255);
    pls->scol0(kInk, 30, 30, 30);
    pls->scol0(kGrid, 225, 225, 225);
    pls->init();
    pls->adv(0);
    pls->schr(kCharMm, 1.0);
    return pls;
  }
  // Call after the stream is destroyed (plend writes the file).
  void commit() {
    const int fd = ::open(tmp_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw Error(path_ + ": the plotter wrote no file: " + errno_text());
    const off_t size = ::lseek(fd, 0, SEEK_END);
    const bool synced = ::fsync(fd) == 0;
    ::close(fd);
    if (size <= 0) throw Error(path_ + ": the plotter wrote an empty file");
    if (!synced) throw Error(path_ + ": fsync failed: " + errno_text());
    if (::rename(tmp_.c_str(), path_.c_str()) != 0) throw Error(path_ + ": rename failed: " + errno_text());
    committed_ = true;
  }

 private:
  std::string path_, tmp_, device_;
  bool committed_ = false;
};

void set_colour(plstream& pls, int slot, std::array<uint8_t, 3> rgb, double alpha) {
  pls.scol0a(slot, rgb[0], rgb[1], rgb[2], alpha);
}

// Legend entries: one per distinct series name, in first-seen order.
struct LegendEntry {
  std::string text;
  int colour;
  bool dashed, markers;
};

// Approximate width of text at the default character size, as a fraction of the page width
// (cairo's sans at PLplot's default height is ~8.5 px per character on average).
double text_width(size_t chars, int page_width) {
  return (0.62 * kCharMm * kDpi / 25.4 * double(chars)) / double(page_width);
}

// Axis labels and the panel title around the current viewport: the y label clear of tick
// labels as wide as "100%".
void panel_labels(plstream& pls, const std::string& x, const std::string& y, const std::string& title) {
  pls.col0(kInk);
  pls.mtex("b", 3.2, 0.5, 0.5, escaped(x).c_str());
  pls.mtex("l", 5.0, 0.5, 0.5, escaped(y).c_str());
  pls.mtex("t", 1.0, 0.5, 0.5, escaped(title).c_str());
}

void draw_legend(plstream& pls, const std::vector<LegendEntry>& entries) {
  if (entries.empty()) return;
  const PLINT n = static_cast<PLINT>(entries.size());
  std::vector<PLINT> opt(n), text_colours(n, kInk), line_colours(n), line_styles(n), symbol_colours(n),
      symbol_numbers(n, 1), box_colours(n, 0), box_patterns(n, 0);
  std::vector<PLFLT> line_widths(n, 2.0), symbol_scales(n, 0.8), box_scales(n, 0.8), box_widths(n, 1.0);
  std::vector<std::string> texts(n), symbol_strings(n, "\u25CF");
  std::vector<const char*> text_ptrs(n), symbol_ptrs(n);
  for (PLINT i = 0; i < n; ++i) {
    const LegendEntry& e = entries[static_cast<size_t>(i)];
    opt[i] = PL_LEGEND_LINE | (e.markers ? PL_LEGEND_SYMBOL : 0);
    line_colours[i] = symbol_colours[i] = e.colour;
    line_styles[i] = e.dashed ? 2 : 1;
    texts[i] = escaped(e.text);
    text_ptrs[i] = texts[i].c_str();
    symbol_ptrs[i] = symbol_strings[i].c_str();
  }
  PLFLT w = 0, h = 0;
  // Outside the last panel, on its right, centred vertically: it can never cover a curve.
  pls.legend(&w, &h, PL_LEGEND_NULL, PL_POSITION_RIGHT | PL_POSITION_OUTSIDE | PL_POSITION_VIEWPORT,
             0.02, 0.0, 0.06, 0, kInk, 1, 0, 0, n, opt.data(), 0.8, 1.0, 2.0, 0.0, text_colours.data(),
             text_ptrs.data(), box_colours.data(), box_patterns.data(), box_scales.data(), box_widths.data(),
             line_colours.data(), line_styles.data(), line_widths.data(), symbol_colours.data(),
             symbol_scales.data(), symbol_numbers.data(), symbol_ptrs.data());
}

void draw_axes(plstream& pls, const char* xopt, const char* yopt) {
  pls.col0(kGrid);
  pls.width(1.0);
  pls.box("g", 0, 0, "g", 0, 0);
  pls.col0(kInk);
  pls.box(xopt, 0, 0, yopt, 0, 0);
}

}  // namespace

std::array<uint8_t, 3> palette_colour(size_t i) { return kTableau[i % kTableau.size()]; }

std::vector<double> ewma(const std::vector<double>& y, double alpha) {
  std::vector<double> out(y.size());
  for (size_t i = 0; i < y.size(); ++i) out[i] = i == 0 ? y[0] : alpha * y[i] + (1 - alpha) * out[i - 1];
  return out;
}

void write_figure(const std::string& path, const Figure& fig) {
  if (fig.panels.empty()) throw Error(path + ": a figure needs at least one panel");
  for (const auto& p : fig.panels) {
    for (const auto& s : p.series) {
      const bool band = !s.band_lo.empty() || !s.band_hi.empty();
      if (s.y.size() != s.x.size() ||
          (band && (s.band_lo.size() != s.x.size() || s.band_hi.size() != s.x.size()))) {
        throw Error(path + ": series '" + s.name + "' has mismatched point counts");
      }
      for (size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) ||
            (band && (!std::isfinite(s.band_lo[i]) || !std::isfinite(s.band_hi[i])))) {
          throw Error(path + ": series '" + s.name + "' has a non-finite value");
        }
      }
    }
  }
  std::lock_guard<std::mutex> lock(g_plot_mutex);
  FigureFile file(path);

  // Colours by legend entry (distinct series names).
  std::vector<LegendEntry> legend;
  std::vector<std::array<uint8_t, 3>> rgbs;
  auto entry_of = [&](const PlotSeries& s) {
    for (size_t i = 0; i < legend.size(); ++i) {
      if (legend[i].text == s.name && rgbs[i] == s.rgb && legend[i].dashed == s.dashed) return int(i);
    }
    legend.push_back({s.name, 0, s.dashed, s.markers});
    rgbs.push_back(s.rgb);
    return int(legend.size() - 1);
  };
  size_t longest = 0;
  for (const auto& p : fig.panels) {
    for (const auto& s : p.series) {
      if (s.x.empty()) continue;
      entry_of(s);
      longest = std::max(longest, s.name.size());
    }
  }
  const int ncol = static_cast<int>(legend.size());
  {
    auto pls = file.open(fig.width, fig.height, std::max(1, ncol));
    for (int i = 0; i < ncol; ++i) {
      set_colour(*pls, kFirstColour + i, rgbs[size_t(i)], 1.0);
      set_colour(*pls, kFirstColour + ncol + i, rgbs[size_t(i)], 0.18);
      legend[size_t(i)].colour = kFirstColour + i;
    }
    // Layout in normalised page coordinates: panels left to right, the legend column after them.
    const double legend_w = ncol > 0 ? text_width(longest, fig.width) + 75.0 / fig.width : 0.0;
    const double left = 80.0 / fig.width, gap = 85.0 / fig.width;
    const double right = 1.0 - legend_w - 20.0 / fig.width;
    const double bottom = 55.0 / fig.height;
    const double top = 1.0 - (fig.title.empty() ? 35.0 : 70.0) / fig.height;
    const size_t np = fig.panels.size();
    const double pw = (right - left - gap * double(np - 1)) / double(np);
    if (pw < 0.1) throw Error(path + ": figure too narrow for its panels and legend");
    AxisFormat fmt;
    for (size_t k = 0; k < np; ++k) {
      const PlotPanel& p = fig.panels[k];
      double x_min = 0, x_max = 1, y_min = p.y_min, y_max = p.y_max;
      bool any = false;
      for (const auto& s : p.series) {
        for (size_t i = 0; i < s.x.size(); ++i) {
          const double lo = s.band_lo.empty() ? s.y[i] : std::min(s.y[i], s.band_lo[i]);
          const double hi = s.band_hi.empty() ? s.y[i] : std::max(s.y[i], s.band_hi[i]);
          if (!any) {
            x_min = x_max = s.x[i];
            if (p.y_auto) y_min = lo, y_max = hi;
            any = true;
          }
          x_min = std::min(x_min, s.x[i]);
          x_max = std::max(x_max, s.x[i]);
          if (p.y_auto) y_min = std::min(y_min, lo), y_max = std::max(y_max, hi);
        }
      }
      x_min = std::min(x_min, 0.0);
      if (x_max <= x_min) x_max = x_min + 1;
      if (y_max <= y_min) y_max = y_min + 1;
      // A little room so points on 0 % or 100 % are not drawn on the frame.
      const double pad = 0.03 * (y_max - y_min);
      const double x0 = left + double(k) * (pw + gap);
      pls->vpor(x0, x0 + pw, bottom, top);
      pls->wind(x_min, x_max, y_min - pad, y_max + pad);
      fmt.y_percent = p.y_percent;
      pls->slabelfunc(label_ticks, &fmt);
      draw_axes(*pls, "bcnsto", "bcnstvo");
      panel_labels(*pls, p.x_label, p.y_label, p.title);
      for (const auto& s : p.series) {
        if (s.x.empty()) continue;
        const int e = entry_of(s);
        const PLINT n = static_cast<PLINT>(s.x.size());
        if (!s.band_lo.empty()) {
          // Clamped to the window: PLplot's polygon clipping can drop a polygon that encloses
          // a corner of the viewport.
          const double w_lo = y_min - pad, w_hi = y_max + pad;
          auto clamp = [&](double v) { return std::min(w_hi, std::max(w_lo, v)); };
          std::vector<PLFLT> bx(s.x), by;
          for (double v : s.band_lo) by.push_back(clamp(v));
          for (size_t i = s.x.size(); i-- > 0;) {
            bx.push_back(s.x[i]);
            by.push_back(clamp(s.band_hi[i]));
          }
          pls->col0(kFirstColour + ncol + e);
          pls->fill(static_cast<PLINT>(bx.size()), bx.data(), by.data());
        }
        pls->col0(kFirstColour + e);
        pls->width(2.0);
        pls->lsty(s.dashed ? 2 : 1);
        pls->line(n, s.x.data(), s.y.data());
        pls->lsty(1);
        if (s.markers) {
          pls->schr(0, 0.8);
          pls->string(n, s.x.data(), s.y.data(), "\u25CF");
          pls->schr(0, 1.0);
        }
      }
      pls->width(1.0);
    }
    draw_legend(*pls, legend);
    if (!fig.title.empty()) {
      pls->vpor(left, right, bottom, top);
      pls->col0(kInk);
      pls->schr(0, 1.15);
      pls->mtex("t", 3.2, 0.5, 0.5, escaped(fig.title).c_str());
      pls->schr(0, 1.0);
    }
    pls->slabelfunc(nullptr, nullptr);
  }  // ~plstream: plend1 writes and closes the file
  file.commit();
}

void write_line_plot(const std::string& path, const PlotSpec& spec, const std::vector<PlotSeries>& series) {
  Figure fig;
  fig.width = spec.width;
  fig.height = spec.height;
  PlotPanel panel;
  panel.title = spec.title;
  panel.x_label = spec.x_label;
  panel.y_label = spec.y_label;
  panel.y_min = spec.y_min;
  panel.y_max = spec.y_max;
  panel.y_auto = spec.y_auto;
  panel.y_percent = spec.y_percent;
  panel.series = series;
  fig.panels.push_back(std::move(panel));
  write_figure(path, fig);
}

void write_interval_figure(const std::string& path, const IntervalFigure& fig) {
  if (fig.panels.empty()) throw Error(path + ": a figure needs at least one panel");
  const size_t rows = fig.panels[0].rows.size();
  size_t longest = 0;
  for (const auto& p : fig.panels) {
    if (p.rows.size() != rows) throw Error(path + ": interval panels must have the same rows");
    if (!(p.x_max > p.x_min)) throw Error(path + ": interval panel '" + p.title + "' has an empty x range");
    for (const auto& r : p.rows) {
      if (!std::isfinite(r.value) || !std::isfinite(r.lo) || !std::isfinite(r.hi)) {
        throw Error(path + ": interval row '" + r.name + "' has a non-finite value");
      }
      longest = std::max(longest, r.name.size());
    }
  }
  if (rows == 0) throw Error(path + ": an interval figure needs at least one row");
  std::lock_guard<std::mutex> lock(g_plot_mutex);
  FigureFile file(path);
  {
    const int nr = static_cast<int>(rows);
    auto pls = file.open(fig.width, fig.height, nr);
    for (int i = 0; i < nr; ++i) {
      set_colour(*pls, kFirstColour + i, fig.panels[0].rows[size_t(i)].rgb, 1.0);
      set_colour(*pls, kFirstColour + nr + i, fig.panels[0].rows[size_t(i)].rgb, 0.45);
    }
    const double left = text_width(longest, fig.width) + 30.0 / fig.width, gap = 50.0 / fig.width;
    const double right = 1.0 - 25.0 / fig.width;
    const double bottom = 55.0 / fig.height;
    const double top = 1.0 - (fig.title.empty() ? 35.0 : 70.0) / fig.height;
    const size_t np = fig.panels.size();
    const double pw = (right - left - gap * double(np - 1)) / double(np);
    if (pw < 0.1) throw Error(path + ": figure too narrow for its panels");
    AxisFormat fmt;
    fmt.x_count = false;
    for (size_t k = 0; k < np; ++k) {
      const IntervalPanel& p = fig.panels[k];
      const double x0 = left + double(k) * (pw + gap);
      pls->vpor(x0, x0 + pw, bottom, top);
      // Row i (from the top) is centred on y = rows - i.
      pls->wind(p.x_min, p.x_max, 0.4, double(rows) + 0.6);
      fmt.y_percent = false;
      pls->slabelfunc(label_ticks, &fmt);
      // The x axis only (percent or plain), no y ticks: the rows are named on the left.
      if (p.x_percent) {
        fmt.x_count = false;
        pls->col0(kGrid);
        pls->box("g", 0, 0, "", 0, 0);
        pls->col0(kInk);
        pls->box("bcnsto", 0, 0, "bc", 0, 0);
      } else {
        fmt.x_count = true;
        draw_axes(*pls, "bcnst", "bc");
      }
      panel_labels(*pls, p.x_label, "", p.title);
      for (size_t i = 0; i < rows; ++i) {
        const IntervalRow& r = p.rows[i];
        const double y = double(rows - i);
        const double h = 0.28;
        PLFLT bx[4] = {r.lo, r.hi, r.hi, r.lo}, by[4] = {y - h, y - h, y + h, y + h};
        pls->col0(kFirstColour + nr + int(i));
        pls->fill(4, bx, by);
        pls->col0(kFirstColour + int(i));
        pls->width(3.0);
        pls->join(r.value, y - h - 0.08, r.value, y + h + 0.08);
        pls->width(1.0);
        if (k == 0) {
          pls->col0(kInk);
          pls->mtex("lv", 0.8, (y - 0.4) / (double(rows) + 0.2), 1.0, escaped(r.name).c_str());
        }
      }
    }
    if (!fig.title.empty()) {
      pls->vpor(left, right, bottom, top);
      pls->col0(kInk);
      pls->schr(0, 1.15);
      pls->mtex("t", 3.2, 0.5, 0.5, escaped(fig.title).c_str());
      pls->schr(0, 1.0);
    }
    pls->slabelfunc(nullptr, nullptr);
  }
  file.commit();
}

}  // namespace hands
