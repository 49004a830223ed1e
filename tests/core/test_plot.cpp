#include <gtest/gtest.h>

#include <filesystem>

#include "core/csv.hpp"
#include "core/files.hpp"
#include "core/plot.hpp"

namespace hands {

TEST(Plot, WritesPngOfRequestedSize) {
  const auto path = (std::filesystem::temp_directory_path() / "hands_plot.png").string();
  PlotSpec spec;
  spec.title = "test";
  spec.width = 320;
  spec.height = 200;
  write_line_plot(path, spec, {{"a", {0, 1, 2}, {0, 0.5, 1}, {200, 0, 0}}, {"empty", {}, {}, {}}});
  const std::string png = read_file(path);
  ASSERT_GT(png.size(), 24u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  auto be32 = [&](size_t at) {
    return (uint32_t(uint8_t(png[at])) << 24) | (uint32_t(uint8_t(png[at + 1])) << 16) |
           (uint32_t(uint8_t(png[at + 2])) << 8) | uint32_t(uint8_t(png[at + 3]));
  };
  EXPECT_EQ(be32(16), 320u);
  EXPECT_EQ(be32(20), 200u);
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
