// Files written so that a crash never leaves a half-written one: write a temporary beside the
// target, fsync, rename over it.
#pragma once
#include <cstdint>
#include <string>
#include <string_view>

namespace hands {

void write_file_atomic(const std::string& path, std::string_view bytes);
std::string read_file(const std::string& path);

// RGB8 image, rows top first, written as PNG atomically.
void write_png(const std::string& path, const uint8_t* rgb, int width, int height);  // (H, W, 3)

}  // namespace hands
