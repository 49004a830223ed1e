#include "core/csv.hpp"

#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "core/error.hpp"

namespace hands {

CsvLog::CsvLog(const std::string& path, const std::vector<std::string>& columns)
    : path_(path), columns_(columns.size()) {
  f_ = std::fopen(path.c_str(), "ab");
  if (!f_) throw Error(path + ": cannot open for appending: " + std::strerror(errno));
  bytes_ = std::filesystem::file_size(path);
  if (bytes_ == 0) {
    std::string header;
    for (size_t i = 0; i < columns.size(); ++i) header += (i ? "," : "") + columns[i];
    header += "\n";
    std::fputs(header.c_str(), f_);
    std::fflush(f_);
    bytes_ = header.size();
  }
}

CsvLog::~CsvLog() {
  if (f_) std::fclose(f_);
}

void CsvLog::row(const std::vector<double>& values) {
  if (values.size() != columns_) throw Error(path_ + ": row has the wrong number of values");
  std::string line;
  char buf[64];
  for (size_t i = 0; i < values.size(); ++i) {
    const double v = values[i];
    if (v == std::floor(v) && std::fabs(v) < 1e15) {
      std::snprintf(buf, sizeof(buf), "%s%.0f", i ? "," : "", v);
    } else {
      std::snprintf(buf, sizeof(buf), "%s%.6g", i ? "," : "", v);
    }
    line += buf;
  }
  line += "\n";
  if (std::fputs(line.c_str(), f_) < 0 || std::fflush(f_) != 0) {
    throw Error(path_ + ": write failed: " + std::strerror(errno));
  }
  bytes_ += line.size();
}

void CsvLog::sync() {
  if (std::fflush(f_) != 0 || ::fsync(::fileno(f_)) != 0) {
    throw Error(path_ + ": cannot write to the disk: " + std::strerror(errno));
  }
}

void CsvLog::truncate(uint64_t bytes) {
  std::fflush(f_);
  const uint64_t have = std::filesystem::file_size(path_);
  if (have < bytes) {
    throw Error(path_ + ": holds " + std::to_string(have) + " bytes but the checkpoint counts " +
                std::to_string(bytes) + " (rows lost since it was written); the run cannot resume exactly");
  }
  if (::ftruncate(::fileno(f_), static_cast<off_t>(bytes)) != 0) {
    throw Error(path_ + ": cannot truncate: " + std::strerror(errno));
  }
  std::fseek(f_, 0, SEEK_END);
  bytes_ = bytes;
}

std::map<std::string, std::vector<double>> read_csv_columns(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw Error(path + ": cannot open: " + std::strerror(errno));
  std::vector<std::string> names;
  std::map<std::string, std::vector<double>> cols;
  char buf[8192];
  bool header = true;
  while (std::fgets(buf, sizeof(buf), f)) {
    std::string line(buf);
    while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.pop_back();
    if (line.empty()) continue;
    std::vector<std::string> cells;
    size_t at = 0;
    while (true) {
      const size_t comma = line.find(',', at);
      cells.push_back(line.substr(at, comma - at));
      if (comma == std::string::npos) break;
      at = comma + 1;
    }
    if (header) {
      names = cells;
      for (const auto& n : names) cols[n];
      header = false;
      continue;
    }
    for (size_t i = 0; i < names.size() && i < cells.size(); ++i) {
      cols[names[i]].push_back(std::strtod(cells[i].c_str(), nullptr));
    }
  }
  std::fclose(f);
  return cols;
}

}  // namespace hands
