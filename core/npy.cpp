#include "core/npy.hpp"

#include <bit>
#include <cstring>

#include "core/error.hpp"
#include "core/files.hpp"

namespace hands {

static_assert(std::endian::native == std::endian::little, ".npy I/O assumes a little-endian host");

namespace {

constexpr char kMagic[] = "\x93NUMPY";  // 6 bytes, then major and minor version

void write_any(const std::string& path, NpyType type, const void* data,
               const std::vector<int64_t>& shape) {
  int64_t n = 1;
  std::string dims;
  for (int64_t d : shape) {
    if (d < 0) throw Error(path + ": negative dimension in shape " + shape_string(shape));
    n *= d;
    dims += std::to_string(d) + ", ";
  }
  if (shape.size() > 1) dims.resize(dims.size() - 2);  // "(2, 3)"; a 1-D shape keeps "(4,)"
  if (shape.size() == 1) dims.resize(dims.size() - 1);
  std::string header = std::string("{'descr': '") + npy_descr(type) +
                       "', 'fortran_order': False, 'shape': (" + dims + "), }";
  // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64 bytes.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header += '\n';
  if (header.size() > 65535) throw Error(path + ": .npy header too long");
  std::string out(kMagic, 6);
  out += '\x01';
  out += '\x00';
  out += static_cast<char>(header.size() & 0xff);
  out += static_cast<char>(header.size() >> 8);
  out += header;
  out.append(static_cast<const char*>(data), static_cast<size_t>(n) * npy_size(type));
  write_file_atomic(path, out);
}

// The text after `'key':` in the header dict, with leading spaces skipped.
size_t value_at(const std::string& header, const std::string& key, const std::string& path) {
  const std::string k = "'" + key + "':";
  const size_t at = header.find(k);
  if (at == std::string::npos) throw Error(path + ": .npy header has no '" + key + "': " + header);
  size_t v = at + k.size();
  while (v < header.size() && header[v] == ' ') ++v;
  return v;
}

template <class T>
std::vector<T> values(const NpyArray& a, NpyType want, const std::string& what) {
  if (a.type != want) {
    throw Error(what + ": dtype " + npy_descr(a.type) + " where " + npy_descr(want) + " was expected");
  }
  std::vector<T> v(static_cast<size_t>(a.count()));
  std::memcpy(v.data(), a.bytes.data(), v.size() * sizeof(T));
  return v;
}

}  // namespace

const char* npy_descr(NpyType t) {
  switch (t) {
    case NpyType::F32: return "<f4";
    case NpyType::U8: return "|u1";
    case NpyType::I32: return "<i4";
  }
  return "?";
}

size_t npy_size(NpyType t) { return t == NpyType::U8 ? 1 : 4; }

int64_t NpyArray::count() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::vector<float> NpyArray::f32(const std::string& what) const { return values<float>(*this, NpyType::F32, what); }
std::vector<uint8_t> NpyArray::u8(const std::string& what) const { return values<uint8_t>(*this, NpyType::U8, what); }
std::vector<int32_t> NpyArray::i32(const std::string& what) const { return values<int32_t>(*this, NpyType::I32, what); }

void write_npy(const std::string& path, const float* data, const std::vector<int64_t>& shape) {
  write_any(path, NpyType::F32, data, shape);
}
void write_npy(const std::string& path, const uint8_t* data, const std::vector<int64_t>& shape) {
  write_any(path, NpyType::U8, data, shape);
}
void write_npy(const std::string& path, const int32_t* data, const std::vector<int64_t>& shape) {
  write_any(path, NpyType::I32, data, shape);
}

NpyArray read_npy(const std::string& path) {
  const std::string file = read_file(path);
  if (file.size() < 10 || file.compare(0, 6, kMagic, 6) != 0) throw Error(path + ": not a .npy file (bad magic)");
  const int major = static_cast<uint8_t>(file[6]);
  size_t header_len = 0, start = 0;
  if (major == 1) {
    header_len = static_cast<uint8_t>(file[8]) | (size_t{static_cast<uint8_t>(file[9])} << 8);
    start = 10;
  } else if (major == 2 && file.size() >= 12) {
    for (int i = 0; i < 4; ++i) header_len |= size_t{static_cast<uint8_t>(file[8 + i])} << (8 * i);
    start = 12;
  } else {
    throw Error(path + ": unsupported .npy version " + std::to_string(major));
  }
  if (file.size() < start + header_len) throw Error(path + ": truncated .npy header");
  const std::string header = file.substr(start, header_len);

  NpyArray a;
  {
    const size_t v = value_at(header, "descr", path);
    const size_t end = header.find('\'', v + 1);
    if (header[v] != '\'' || end == std::string::npos) throw Error(path + ": bad descr in .npy header: " + header);
    const std::string d = header.substr(v + 1, end - v - 1);
    if (d == "<f4") a.type = NpyType::F32;
    else if (d == "|u1" || d == "<u1") a.type = NpyType::U8;
    else if (d == "<i4") a.type = NpyType::I32;
    else throw Error(path + ": dtype '" + d + "' (only <f4, |u1, <i4 are read)");
  }
  if (header.compare(value_at(header, "fortran_order", path), 5, "False") != 0) {
    throw Error(path + ": Fortran-order arrays are not read");
  }
  {
    size_t v = value_at(header, "shape", path);
    if (header[v] != '(') throw Error(path + ": bad shape in .npy header: " + header);
    const size_t end = header.find(')', v);
    if (end == std::string::npos) throw Error(path + ": bad shape in .npy header: " + header);
    ++v;
    while (v < end) {
      while (v < end && (header[v] == ' ' || header[v] == ',')) ++v;
      if (v == end) break;
      size_t used = 0;
      int64_t d = 0;
      try {
        d = std::stoll(header.substr(v, end - v), &used);
      } catch (const std::exception&) {
        throw Error(path + ": bad shape in .npy header: " + header);
      }
      if (d < 0 || used == 0) throw Error(path + ": bad shape in .npy header: " + header);
      a.shape.push_back(d);
      v += used;
    }
  }
  const size_t want = static_cast<size_t>(a.count()) * npy_size(a.type);
  const size_t have = file.size() - start - header_len;
  if (have != want) {
    throw Error(path + ": holds " + std::to_string(have) + " data bytes where shape " +
                shape_string(a.shape) + " of " + npy_descr(a.type) + " needs " + std::to_string(want));
  }
  a.bytes = file.substr(start + header_len);
  return a;
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + (shape.size() == 1 ? ",)" : ")");
}

}  // namespace hands
