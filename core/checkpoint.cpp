#include "core/checkpoint.hpp"

#include <array>

#include "core/files.hpp"

namespace hands {

namespace {

constexpr uint64_t kMagic = 0x54504b4344534e48ull;  // "HNSDCKPT"
constexpr uint32_t kVersion = 1;

std::array<uint32_t, 256> make_crc_table() {
  std::array<uint32_t, 256> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[i] = c;
  }
  return t;
}

}  // namespace

uint32_t crc32(const void* data, size_t n, uint32_t crc) {
  static const std::array<uint32_t, 256> table = make_crc_table();
  const auto* p = static_cast<const uint8_t*>(data);
  crc = ~crc;
  for (size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xffu] ^ (crc >> 8);
  return ~crc;
}

const std::string& CheckpointFile::get(const std::string& section) const {
  const auto it = sections_.find(section);
  if (it == sections_.end()) throw Error(path_ + ": checkpoint has no section '" + section + "'");
  return it->second;
}

// Layout: magic, version, section count, then per section: name, length, CRC, bytes; finally
// the CRC of everything before it.
void CheckpointFile::write(const std::string& path) const {
  ByteWriter w;
  w.put(kMagic);
  w.put(kVersion);
  w.put<uint32_t>(static_cast<uint32_t>(sections_.size()));
  for (const auto& [name, bytes] : sections_) {
    w.put_string(name);
    w.put<uint32_t>(crc32(bytes.data(), bytes.size()));
    w.put_string(bytes);
  }
  const uint32_t total = crc32(w.bytes().data(), w.bytes().size());
  w.put(total);
  write_file_atomic(path, w.bytes());
}

CheckpointFile CheckpointFile::read(const std::string& path) {
  const std::string bytes = read_file(path);
  if (bytes.size() < 20) throw Error(path + ": checkpoint is truncated (" + std::to_string(bytes.size()) + " bytes)");
  uint32_t stored = 0;
  std::memcpy(&stored, bytes.data() + bytes.size() - 4, 4);
  ByteReader r(std::string_view(bytes).substr(0, bytes.size() - 4), path);
  if (r.get<uint64_t>() != kMagic) throw Error(path + ": not a hands checkpoint");
  if (r.get<uint32_t>() != kVersion) throw Error(path + ": checkpoint version not supported");
  if (crc32(bytes.data(), bytes.size() - 4) != stored) {
    throw Error(path + ": checkpoint is corrupt or truncated (checksum mismatch)");
  }
  CheckpointFile f;
  f.path_ = path;
  const uint32_t n = r.get<uint32_t>();
  for (uint32_t i = 0; i < n; ++i) {
    const std::string name = r.get_string();
    const uint32_t crc = r.get<uint32_t>();
    std::string data = r.get_string();
    if (crc32(data.data(), data.size()) != crc) throw Error(path + ": section '" + name + "' is corrupt");
    f.sections_[name] = std::move(data);
  }
  if (!r.done()) throw Error(path + ": checkpoint has trailing bytes");
  return f;
}

}  // namespace hands
