#include <gtest/gtest.h>
#include <png.h>

#include <cmath>
#include <filesystem>

#include "core/csv.hpp"
#include "core/error.hpp"
#include "core/files.hpp"
#include "core/plot.hpp"

namespace hands {

namespace {

namespace fs = std::filesystem;

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;
  // Pixels within `tol` of colour c.
  size_t count(std::array<uint8_t, 3> c, int tol = 6) const {
    size_t n = 0;
    for (size_t i = 0; i + 2 < rgb.size(); i += 3) {
      n += std::abs(rgb[i] - c[0]) <= tol && std::abs(rgb[i + 1] - c[1]) <= tol && std::abs(rgb[i + 2] - c[2]) <= tol;
    }
    return n;
  }
};

// Decodes the whole file with libpng (checks the signature, every chunk CRC and the zlib
// stream), or fails the test.
Image decode_png(const std::string& path) {
  png_image img{};
  img.version = PNG_IMAGE_VERSION;
  Image out;
  if (!png_image_begin_read_from_file(&img, path.c_str())) {
    ADD_FAILURE() << path << ": not a PNG: " << img.message;
    return out;
  }
  img.format = PNG_FORMAT_RGB;
  out.width = int(img.width);
  out.height = int(img.height);
  out.rgb.resize(PNG_IMAGE_SIZE(img));
  if (!png_image_finish_read(&img, nullptr, out.rgb.data(), 0, nullptr)) {
    ADD_FAILURE() << path << ": corrupt PNG: " << img.message;
  }
  png_image_free(&img);
  return out;
}

std::string temp(const std::string& name) { return (fs::temp_directory_path() / name).string(); }

}  // namespace

TEST(Plot, WritesAValidPngOfRequestedSizeWithTheData) {
  const auto path = temp("hands_plot.png");
  fs::remove(path);
  PlotSpec spec;
  spec.title = "test";
  spec.x_label = "frames";
  spec.y_label = "success";
  spec.y_percent = true;
  spec.width = 640;
  spec.height = 400;
  PlotSeries a{"a", {0, 1000, 2000}, {0, 0.5, 1}, {200, 0, 0}};
  a.band_lo = {0, 0.4, 0.9};
  a.band_hi = {0.1, 0.6, 1.0};
  write_line_plot(path, spec, {a, {"empty", {}, {}, {0, 0, 200}}});
  const Image img = decode_png(path);
  EXPECT_EQ(img.width, 640);
  EXPECT_EQ(img.height, 400);
  // The curve is drawn in its colour (a 2-px line over ~500 px), the background is white.
  EXPECT_GT(img.count({200, 0, 0}), 300u);
  EXPECT_GT(img.count({255, 255, 255}), size_t(640 * 400 / 2));
  // Nothing left beside the target.
  for (const auto& e : fs::directory_iterator(fs::temp_directory_path())) {
    EXPECT_EQ(e.path().string().find(path + ".tmp"), std::string::npos) << e.path();
  }
}

TEST(Plot, LegendSitsRightOfThePanelNotOnIt) {
  // A band from 0 % to 100 % over the whole x range paints the whole panel pink; the legend's
  // text (ink) must be found right of that pink box and nowhere inside it.
  const auto path = temp("hands_plot_legend.png");
  PlotSpec spec;
  spec.width = 800;
  spec.height = 400;
  PlotSeries s{"a long legend entry", {0, 10}, {0.5, 0.5}, {200, 0, 0}};
  s.band_lo = {-0.5, -0.5};
  s.band_hi = {1.5, 1.5};
  s.markers = false;
  write_line_plot(path, spec, {s});
  const Image img = decode_png(path);
  ASSERT_EQ(img.width, 800);
  auto px = [&](int x, int y) { return &img.rgb[(size_t(y) * img.width + x) * 3]; };
  auto near = [](const uint8_t* p, int r, int g, int b) {
    return std::abs(p[0] - r) <= 8 && std::abs(p[1] - g) <= 8 && std::abs(p[2] - b) <= 8;
  };
  int x0 = img.width, x1 = -1, y0 = img.height, y1 = -1;  // the pink box
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      if (near(px(x, y), 245, 209, 209)) x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  }
  ASSERT_GT(x1 - x0, 300) << "the band should fill the panel";
  size_t ink_inside = 0, ink_right = 0;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      if (!near(px(x, y), 30, 30, 30)) continue;
      if (x > x0 + 3 && x < x1 - 3 && y > y0 + 3 && y < y1 - 3) ++ink_inside;
      if (x > x1 + 3) ++ink_right;
    }
  }
  EXPECT_EQ(ink_inside, 0u) << "something is drawn in ink on top of the data";
  EXPECT_GT(ink_right, 50u) << "the legend text should be right of the panel";
}

TEST(Plot, WritesSvg) {
  const auto path = temp("hands_plot.svg");
  fs::remove(path);
  write_line_plot(path, {}, {{"a", {0, 1, 2}, {0, 0.5, 1}, {200, 0, 0}}});
  const std::string svg = read_file(path);
  EXPECT_NE(svg.find("<svg"), std::string::npos);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
}

TEST(Plot, IntervalFigureIsAValidPng) {
  const auto path = temp("hands_interval.png");
  IntervalFigure fig;
  fig.width = 700;
  fig.height = 300;
  IntervalPanel p;
  p.title = "IQM";
  p.x_percent = true;
  p.rows = {{"h+p", 0.7, 0.6, 0.8, {31, 119, 180}}, {"3+p", 0.5, 0.4, 0.55, {214, 39, 40}}};
  fig.panels = {p, p};
  write_interval_figure(path, fig);
  const Image img = decode_png(path);
  EXPECT_EQ(img.width, 700);
  EXPECT_EQ(img.height, 300);
  EXPECT_GT(img.count({214, 39, 40}), 20u);
}

TEST(Plot, BadRequestsAreErrorsNotCrashes) {
  EXPECT_THROW(write_line_plot(temp("hands_plot.jpg"), {}, {}), Error);
  EXPECT_THROW(write_line_plot("/nonexistent-dir/x.png", {}, {}), Error);
  PlotSeries nan{"nan", {0, 1}, {0, std::nan("")}, {0, 0, 0}};
  EXPECT_THROW(write_line_plot(temp("hands_plot_nan.png"), {}, {nan}), Error);
  PlotSeries short_band{"b", {0, 1}, {0, 1}, {0, 0, 0}};
  short_band.band_lo = {0};
  short_band.band_hi = {0};
  EXPECT_THROW(write_line_plot(temp("hands_plot_band.png"), {}, {short_band}), Error);
}

TEST(Plot, Ewma) {
  const auto s = ewma({0, 1, 1}, 0.5);
  EXPECT_DOUBLE_EQ(s[0], 0);
  EXPECT_DOUBLE_EQ(s[1], 0.5);
  EXPECT_DOUBLE_EQ(s[2], 0.75);
}

TEST(Csv, RoundTripAndTruncate) {
  const auto path = (std::filesystem::temp_directory_path() / "hands_csv.csv").string();
  std::filesystem::remove(path);
  {
    CsvLog log(path, {"frame", "v"});
    log.row({1, 0.5});
    const uint64_t keep = log.bytes();
    log.row({2, 0.25});
    log.truncate(keep);
    log.row({3, 0.125});
  }
  const auto cols = read_csv_columns(path);
  ASSERT_EQ(cols.at("frame").size(), 2u);
  EXPECT_DOUBLE_EQ(cols.at("frame")[1], 3);
  EXPECT_DOUBLE_EQ(cols.at("v")[1], 0.125);
}

}  // namespace hands
