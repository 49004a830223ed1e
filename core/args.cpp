#include "core/args.hpp"

#include <charconv>
#include <cmath>
#include <sstream>

#include "core/error.hpp"

namespace hands {

namespace {
ArgSpec make(std::string key, ArgSpec::Kind kind, std::string def, std::string help) {
  ArgSpec s;
  s.key = std::move(key);
  s.kind = kind;
  s.default_value = std::move(def);
  s.help = std::move(help);
  return s;
}
}  // namespace

ArgSpec ArgSpec::integer(std::string key, int64_t def, int64_t lo, int64_t hi, std::string help) {
  ArgSpec s = make(std::move(key), Kind::Int, std::to_string(def), std::move(help));
  s.min = static_cast<double>(lo);
  s.max = static_cast<double>(hi);
  return s;
}
ArgSpec ArgSpec::real(std::string key, double def, double lo, double hi, std::string help) {
  std::ostringstream os;
  os << def;
  ArgSpec s = make(std::move(key), Kind::Float, os.str(), std::move(help));
  s.min = lo;
  s.max = hi;
  return s;
}
ArgSpec ArgSpec::string(std::string key, std::string def, std::string help) {
  return make(std::move(key), Kind::String, std::move(def), std::move(help));
}
ArgSpec ArgSpec::boolean(std::string key, bool def, std::string help) {
  return make(std::move(key), Kind::Bool, def ? "true" : "false", std::move(help));
}
ArgSpec ArgSpec::choice(std::string key, std::string def, std::vector<std::string> choices,
                        std::string help) {
  ArgSpec s = make(std::move(key), Kind::Choice, std::move(def), std::move(help));
  s.choices = std::move(choices);
  return s;
}

namespace {

int64_t parse_int(const ArgSpec& s, const std::string& v) {
  int64_t out = 0;
  const char* end = v.data() + v.size();
  auto [ptr, ec] = std::from_chars(v.data(), end, out);
  if (ec != std::errc() || ptr != end) throw ArgError(s.key, "expected an integer, got '" + v + "'");
  if (static_cast<double>(out) < s.min || static_cast<double>(out) > s.max) {
    throw ArgError(s.key, "value " + v + " is out of range [" + std::to_string(int64_t(s.min)) +
                              ", " + std::to_string(int64_t(s.max)) + "]");
  }
  return out;
}

double parse_float(const ArgSpec& s, const std::string& v) {
  double out = 0;
  const char* end = v.data() + v.size();
  auto [ptr, ec] = std::from_chars(v.data(), end, out);
  if (ec != std::errc() || ptr != end || !std::isfinite(out)) {
    throw ArgError(s.key, "expected a finite number, got '" + v + "'");
  }
  if (out < s.min || out > s.max) {
    std::ostringstream os;
    os << "value " << v << " is out of range [" << s.min << ", " << s.max << "]";
    throw ArgError(s.key, os.str());
  }
  return out;
}

bool parse_bool(const ArgSpec& s, const std::string& v) {
  if (v == "true" || v == "1" || v == "yes" || v == "on") return true;
  if (v == "false" || v == "0" || v == "no" || v == "off") return false;
  throw ArgError(s.key, "expected true or false, got '" + v + "'");
}

void validate(const ArgSpec& s, const std::string& v) {
  switch (s.kind) {
    case ArgSpec::Kind::Int: parse_int(s, v); break;
    case ArgSpec::Kind::Float: parse_float(s, v); break;
    case ArgSpec::Kind::Bool: parse_bool(s, v); break;
    case ArgSpec::Kind::String: break;
    case ArgSpec::Kind::Choice: {
      for (const auto& c : s.choices) {
        if (c == v) return;
      }
      std::string all;
      for (const auto& c : s.choices) all += (all.empty() ? "" : ", ") + c;
      throw ArgError(s.key, "unknown value '" + v + "' (choose one of: " + all + ")");
    }
  }
}

}  // namespace

Args::Args(std::string command, std::string summary, std::vector<ArgSpec> specs)
    : command_(std::move(command)), summary_(std::move(summary)), specs_(std::move(specs)) {
  for (const auto& s : specs_) values_[s.key] = s.default_value;
}

const ArgSpec& Args::spec(const std::string& key) const {
  for (const auto& s : specs_) {
    if (s.key == key) return s;
  }
  throw ArgError(key, "unknown key for '" + command_ + "' (see hands " + command_ + " --help)");
}

bool Args::parse(const std::vector<std::string>& words) {
  for (const auto& w : words) {
    if (w == "--help" || w == "-h" || w == "help") return false;
  }
  for (const auto& w : words) {
    const auto eq = w.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw ArgError(w, "expected key=value (see hands " + command_ + " --help)");
    }
    const std::string key = w.substr(0, eq);
    if (given_.count(key)) throw ArgError(key, "given more than once");
    set(key, w.substr(eq + 1));
  }
  return true;
}

void Args::set(const std::string& key, const std::string& value) {
  validate(spec(key), value);
  values_[key] = value;
  given_[key] = true;
}

int64_t Args::get_int(const std::string& key) const { return parse_int(spec(key), values_.at(key)); }
double Args::get_float(const std::string& key) const {
  return parse_float(spec(key), values_.at(key));
}
bool Args::get_bool(const std::string& key) const { return parse_bool(spec(key), values_.at(key)); }
const std::string& Args::get_string(const std::string& key) const {
  spec(key);
  return values_.at(key);
}

std::string Args::help() const {
  std::ostringstream os;
  os << "usage: hands " << command_ << " [key=value ...]\n\n" << summary_ << "\n\nkeys:\n";
  for (const auto& s : specs_) {
    std::string k = "  " + s.key + "=" + s.default_value;
    os << k << std::string(k.size() < 28 ? 28 - k.size() : 1, ' ') << s.help;
    if (s.kind == ArgSpec::Kind::Choice) {
      os << " [";
      for (size_t i = 0; i < s.choices.size(); ++i) os << (i ? "|" : "") << s.choices[i];
      os << "]";
    } else if (s.kind == ArgSpec::Kind::Int || s.kind == ArgSpec::Kind::Float) {
      if (s.min > -1e299 || s.max < 1e299) os << " [" << s.min << ", " << s.max << "]";
    }
    os << "\n";
  }
  return os.str();
}

bool Args::same_value(const Args& other, const std::string& key) const {
  switch (spec(key).kind) {
    case ArgSpec::Kind::Int:
      return get_int(key) == other.get_int(key);
    case ArgSpec::Kind::Float:
      return get_float(key) == other.get_float(key);
    case ArgSpec::Kind::Bool:
      return get_bool(key) == other.get_bool(key);
    case ArgSpec::Kind::String:
    case ArgSpec::Kind::Choice:
      break;
  }
  return get_string(key) == other.get_string(key);
}

std::string Args::resolved() const {
  std::string out;
  for (const auto& s : specs_) out += s.key + "=" + values_.at(s.key) + "\n";
  return out;
}

}  // namespace hands
