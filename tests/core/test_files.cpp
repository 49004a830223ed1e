#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <vector>

#include "core/error.hpp"
#include "core/files.hpp"

namespace hands {

TEST(Files, AtomicWriteAndRead) {
  const auto dir = std::filesystem::temp_directory_path() / "hands_test_files";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "a.txt").string();
  write_file_atomic(path, "hello");
  write_file_atomic(path, "world!");
  EXPECT_EQ(read_file(path), "world!");
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
  EXPECT_THROW(read_file((dir / "missing").string()), Error);
  EXPECT_THROW(write_file_atomic("/nonexistent-dir/x", "x"), Error);
}

TEST(Files, PngHasSignature) {
  const auto path = (std::filesystem::temp_directory_path() / "hands_test.png").string();
  std::vector<uint8_t> rgb(4 * 3 * 3, 200);
  write_png(path, rgb.data(), 4, 3);
  const std::string bytes = read_file(path);
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
}

}  // namespace hands

