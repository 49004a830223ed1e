#include "core/progress.hpp"

#include <unistd.h>

#include <cmath>

namespace hands {

Progress::Progress(double every_seconds, std::FILE* out, double every_log_seconds)
    : out_(out), tty_(::isatty(::fileno(out)) != 0), every_(tty_ ? every_seconds : every_log_seconds) {}

Progress::~Progress() { finish(); }

void Progress::update(const std::string& text, bool force) {
  const double now = clock_.seconds();
  if (!force && now - last_ < every_) return;
  last_ = now;
  if (tty_) {
    std::fprintf(out_, "\r\033[2K%s", text.c_str());
    open_line_ = true;
  } else {
    std::fprintf(out_, "[%s] %s\n", format_duration(now).c_str(), text.c_str());
  }
  std::fflush(out_);
}

void Progress::finish() {
  if (tty_ && open_line_) {
    std::fputc('\n', out_);
    std::fflush(out_);
  }
  open_line_ = false;
}

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600) {
    std::snprintf(buf, sizeof(buf), "%ldh%02ldm", s / 3600, (s / 60) % 60);
  } else if (s >= 60) {
    std::snprintf(buf, sizeof(buf), "%ldm%02lds", s / 60, s % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%lds", s);
  }
  return buf;
}

std::string format_count(double n) {
  char buf[32];
  if (n >= 1e6) {
    std::snprintf(buf, sizeof(buf), "%.2fM", n / 1e6);
  } else if (n >= 1e4) {
    std::snprintf(buf, sizeof(buf), "%.1fk", n / 1e3);
  } else {
    std::snprintf(buf, sizeof(buf), "%.0f", n);
  }
  return buf;
}

}  // namespace hands
