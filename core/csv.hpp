// Append-only CSV logs. Every row is flushed, and the byte size after each row is known, so a
// resumed run can cut a log back to what its checkpoint had seen.
#pragma once
#include <cstdio>
#include <map>
#include <string>
#include <vector>

namespace hands {

class CsvLog {
 public:
  // Opens `path` for appending; writes `columns` as the header if the file is new or empty.
  CsvLog(const std::string& path, const std::vector<std::string>& columns);
  ~CsvLog();
  CsvLog(const CsvLog&) = delete;
  CsvLog& operator=(const CsvLog&) = delete;

  void row(const std::vector<double>& values);  // one value per column
  uint64_t bytes() const { return bytes_; }
  const std::string& path() const { return path_; }
  // Writes the rows so far to the disk (fsync), before a checkpoint that counts them.
  void sync();
  // Cuts the file back to `bytes` (from a checkpoint) and continues appending there; refuses a
  // file shorter than that (rows the checkpoint counts are missing).
  void truncate(uint64_t bytes);

 private:
  std::string path_;
  size_t columns_;
  std::FILE* f_ = nullptr;
  uint64_t bytes_ = 0;
};

// Reads a CSV of numbers with a header line into columns by name (for plots and reports).
std::map<std::string, std::vector<double>> read_csv_columns(const std::string& path);

}  // namespace hands
