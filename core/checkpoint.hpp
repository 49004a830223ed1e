// Checkpoint files: named binary sections, each with a CRC-32, written atomically (temp, fsync,
// rename). Reading checks the magic, the version, every length and every CRC, so a truncated or
// corrupt file is refused with an error naming the file and the section.
#pragma once
#include <cstdint>
#include <cstring>
#include <map>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "core/error.hpp"

namespace hands {

uint32_t crc32(const void* data, size_t n, uint32_t crc = 0);

// Appends plain values and arrays to a byte string.
class ByteWriter {
 public:
  template <class T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <class T>
  void put_array(const T* p, size_t n) {
    static_assert(std::is_trivially_copyable_v<T>);
    put<uint64_t>(n);
    bytes_.append(reinterpret_cast<const char*>(p), sizeof(T) * n);
  }
  template <class T>
  void put_vector(const std::vector<T>& v) { put_array(v.data(), v.size()); }
  void put_string(const std::string& s) { put_array(s.data(), s.size()); }
  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

// Reads what a ByteWriter wrote; any read past the end throws Error("<what>: truncated").
class ByteReader {
 public:
  ByteReader(std::string_view bytes, std::string what) : bytes_(bytes), what_(std::move(what)) {}
  template <class T>
  T get() {
    T v;
    take(&v, sizeof(T));
    return v;
  }
  // Reads an array written by put_array into p, which must hold exactly `n` elements.
  template <class T>
  void get_array(T* p, size_t n) {
    const uint64_t have = get<uint64_t>();
    if (have != n) {
      throw Error(what_ + ": holds " + std::to_string(have) + " values where " +
                  std::to_string(n) + " were expected (made by a different configuration?)");
    }
    take(p, sizeof(T) * n);
  }
  template <class T>
  std::vector<T> get_vector() {
    const uint64_t n = get<uint64_t>();
    if (n * sizeof(T) > bytes_.size() - pos_) throw Error(what_ + ": truncated");
    std::vector<T> v(n);
    take(v.data(), sizeof(T) * n);
    return v;
  }
  std::string get_string() {
    auto v = get_vector<char>();
    return std::string(v.begin(), v.end());
  }
  bool done() const { return pos_ == bytes_.size(); }

 private:
  void take(void* out, size_t n) {
    if (n > bytes_.size() - pos_) throw Error(what_ + ": truncated");
    if (n == 0) return;  // an empty array may have no storage (memcpy needs valid pointers)
    std::memcpy(out, bytes_.data() + pos_, n);
    pos_ += n;
  }
  std::string_view bytes_;
  std::string what_;
  size_t pos_ = 0;
};

class CheckpointFile {
 public:
  void set(const std::string& section, std::string bytes) { sections_[section] = std::move(bytes); }
  const std::string& get(const std::string& section) const;
  bool has(const std::string& section) const { return sections_.count(section) != 0; }

  void write(const std::string& path) const;        // atomic
  static CheckpointFile read(const std::string& path);  // validates everything

 private:
  std::map<std::string, std::string> sections_;
  std::string path_;
};

}  // namespace hands
