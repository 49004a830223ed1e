// key=value arguments checked against a declared schema: every key has a type, a range or a
// set of choices, a default and a help line. Unknown keys and bad values throw ArgError.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace hands {

struct ArgSpec {
  enum class Kind { Int, Float, String, Bool, Choice };
  std::string key;
  Kind kind = Kind::String;
  std::string default_value;
  std::string help;
  double min = -1e300, max = 1e300;   // inclusive range for Int/Float
  std::vector<std::string> choices;   // for Choice

  static ArgSpec integer(std::string key, int64_t def, int64_t lo, int64_t hi, std::string help);
  static ArgSpec real(std::string key, double def, double lo, double hi, std::string help);
  static ArgSpec string(std::string key, std::string def, std::string help);
  static ArgSpec boolean(std::string key, bool def, std::string help);
  static ArgSpec choice(std::string key, std::string def, std::vector<std::string> choices,
                        std::string help);
};

class Args {
 public:
  Args(std::string command, std::string summary, std::vector<ArgSpec> specs);

  // Parses `key=value` words; throws ArgError naming the key on an unknown key, a repeated key,
  // a malformed word or a bad value. Returns false if `--help`/`-h` was given.
  bool parse(const std::vector<std::string>& words);
  // Sets one value as if it came from the command line (validated the same way).
  void set(const std::string& key, const std::string& value);

  int64_t get_int(const std::string& key) const;
  double get_float(const std::string& key) const;
  bool get_bool(const std::string& key) const;
  const std::string& get_string(const std::string& key) const;
  bool given(const std::string& key) const { return given_.count(key) != 0; }
  // Whether `key` has the same value here and in `other` (numbers compared as numbers, so
  // 1e-4 equals 0.0001).
  bool same_value(const Args& other, const std::string& key) const;

  std::string help() const;
  // All keys with their resolved values, in declaration order, as `key=value` lines.
  std::string resolved() const;

 private:
  const ArgSpec& spec(const std::string& key) const;
  std::string command_, summary_;
  std::vector<ArgSpec> specs_;
  std::map<std::string, std::string> values_;
  std::map<std::string, bool> given_;
};

}  // namespace hands
