// A live progress line: rewritten in place on a terminal, plain timestamped lines in a log.
#pragma once
#include <cstdio>
#include <string>

#include "core/timer.hpp"

namespace hands {

class Progress {
 public:
  // At most one update per `every_seconds` on a terminal (the line is rewritten in place) and one
  // plain line per `every_log_seconds` elsewhere (a Slurm log would otherwise get a line a second).
  explicit Progress(double every_seconds = 0.5, std::FILE* out = stderr, double every_log_seconds = 60.0);
  ~Progress();
  // Prints `text` if the interval has passed (or `force`); on a terminal it replaces the line.
  void update(const std::string& text, bool force = false);
  // Ends the live line (on a terminal) so later output starts on a new line.
  void finish();
  bool interactive() const { return tty_; }
  double elapsed() const { return clock_.seconds(); }

 private:
  std::FILE* out_;
  bool tty_;
  bool open_line_ = false;
  double every_, last_ = -1e9;
  Stopwatch clock_;
};

// "1h02m", "3m05s", "12s".
std::string format_duration(double seconds);
// "1.23M", "45.6k", "789".
std::string format_count(double n);

}  // namespace hands
