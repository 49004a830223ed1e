// Errors that carry what failed. The `hands` command turns them into one line and an exit code.
#pragma once
#include <stdexcept>
#include <string>

namespace hands {

// Any failure the user can act on: a bad file, a bad value, an unstable simulation.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A bad command-line/config key or value; `hands` exits with code 2 for these.
class ArgError : public Error {
 public:
  ArgError(const std::string& key, const std::string& what)
      : Error(key + ": " + what), key_(key) {}
  const std::string& key() const { return key_; }

 private:
  std::string key_;
};

}  // namespace hands
