// NumPy .npy files (format version 1.0), little-endian float32, uint8 and int32, C order — the
// interchange format with the PyTorch reference. Writing is atomic (core/files.hpp); reading checks
// the magic, the version, the header's dict, the dtype, the shape and the data length, and throws
// hands::Error naming the file on anything it does not accept.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace hands {

enum class NpyType { F32, U8, I32 };
const char* npy_descr(NpyType t);  // "<f4", "|u1", "<i4"
size_t npy_size(NpyType t);        // bytes per element

struct NpyArray {
  NpyType type = NpyType::F32;
  std::vector<int64_t> shape;  // empty: a scalar
  std::string bytes;           // prod(shape) * npy_size(type) bytes, little-endian, C order

  int64_t count() const;  // prod(shape)
  // The values as `T`; throws hands::Error naming `what` if the dtype is not T's.
  std::vector<float> f32(const std::string& what) const;
  std::vector<uint8_t> u8(const std::string& what) const;
  std::vector<int32_t> i32(const std::string& what) const;
};

// Writes data (prod(shape) elements) as a .npy file.
void write_npy(const std::string& path, const float* data, const std::vector<int64_t>& shape);
void write_npy(const std::string& path, const uint8_t* data, const std::vector<int64_t>& shape);
void write_npy(const std::string& path, const int32_t* data, const std::vector<int64_t>& shape);

// Reads and validates a .npy file (v1.0 or 2.0 header, one of the three dtypes, C order).
NpyArray read_npy(const std::string& path);

// "(2, 3)" for messages.
std::string shape_string(const std::vector<int64_t>& shape);

}  // namespace hands
