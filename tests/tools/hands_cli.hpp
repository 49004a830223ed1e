// Runs the `hands` binary (HANDS_BINARY, the path CMake gives the test) as a user would, for the
// command-line tests: the exit code and everything it printed (stdout and stderr together).
#pragma once
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace hands::test {

struct CliResult {
  int code;            // exit code, -1 if it did not exit normally
  std::string output;  // stdout and stderr
};

// `env` is prepended to the command line (e.g. "HANDS_KERNELS=avx2").
inline CliResult run_hands(const std::string& args, const std::string& env = "") {
  const std::string cmd = env + " " + std::string(HANDS_BINARY) + " " + args + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return {-1, "popen failed: " + cmd};
  std::string out;
  std::array<char, 4096> buf{};
  while (size_t n = fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

inline int count_lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

}  // namespace hands::test
