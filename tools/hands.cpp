// `hands <command> [key=value ...]`: the one entry point. Bad keys or values exit with 2 and one
// line naming the key; other failures exit with 1 and one line saying what failed.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "tools/commands.hpp"

namespace {

void print_usage() {
  std::printf("usage: hands <command> [key=value ...]\n\ncommands:\n");
  for (const auto& c : hands::tools::commands()) {
    std::printf("  %-13s %s\n", c.name.c_str(), c.summary.c_str());
  }
  std::printf("\n`hands <command> --help` lists a command's keys and defaults.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    print_usage();
    return argc < 2 ? 2 : 0;
  }
  std::string name = argv[1];
  int first_arg = 2;
  const hands::tools::Command* command = nullptr;
  for (const auto& c : hands::tools::commands()) {
    if (c.name == name) command = &c;
    // Two-word commands ("perf run"): the second word is part of the name.
    if (argc >= 3 && c.name == name + " " + argv[2]) {
      command = &c;
      first_arg = 3;
    }
  }
  if (command) name = command->name;
  if (!command) {
    std::fprintf(stderr, "hands: unknown command '%s' (see hands --help)\n", name.c_str());
    return 2;
  }
  try {
    hands::Args args = command->make_args();
    if (!args.parse(std::vector<std::string>(argv + first_arg, argv + argc))) {
      std::printf("%s", args.help().c_str());
      return 0;
    }
    return command->run(args);
  } catch (const hands::ArgError& e) {
    std::fprintf(stderr, "hands %s: %s\n", name.c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hands %s: error: %s\n", name.c_str(), e.what());
    return 1;
  }
}
