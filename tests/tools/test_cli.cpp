// The `hands` command as a user meets it: exit codes and one-line errors naming the key.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include "core/files.hpp"
#include "tests/tools/hands_cli.hpp"

namespace {

using Result = hands::test::CliResult;

Result run(const std::string& args) { return hands::test::run_hands(args); }

}  // namespace

TEST(Cli, HelpListsCommandsAndKeys) {
  Result r = run("--help");
  EXPECT_EQ(r.code, 0);
  for (const char* c : {"run", "render", "tasks", "expert"}) {
    EXPECT_NE(r.output.find(c), std::string::npos) << c;
  }
  r = run("render --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("envs=8"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("task=button-press"), std::string::npos) << r.output;
}

TEST(Cli, BadArgumentsAreOneLineNamingTheKey) {
  const std::pair<const char*, const char*> cases[] = {
      {"render colour=red", "colour"},          {"render envs=0", "envs"},
      {"render envs=many", "envs"},             {"render task=pick-place", "task"},
      {"render split=validation", "split"},     {"render cameras=h,top", "cameras"},
      {"run steps=-3", "steps"},                {"render size=8", "size"},
      {"render envs=4 envs=5", "envs"},         {"render loose", "loose"},
  };
  for (const auto& [args, key] : cases) {
    const Result r = run(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_EQ(hands::test::count_lines(r.output), 1) << args << ": " << r.output;
    EXPECT_NE(r.output.find(std::string(key) + ":"), std::string::npos) << args << ": " << r.output;
  }
  EXPECT_EQ(run("fly").code, 2);
}

TEST(Cli, RenderWritesAPngGrid) {
  const auto path = std::filesystem::temp_directory_path() / "hands_cli_grid.png";
  std::filesystem::remove(path);
  const Result r = run("render envs=2 size=32 split=test out=" + path.string());
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string png = hands::read_file(path.string());
  ASSERT_GT(png.size(), 24u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  // IHDR: width and height, big-endian, at bytes 16..23: 2 cameras x 32 wide, 2 envs x 32 high,
  // plus the separators.
  auto be32 = [&](size_t at) {
    return (uint32_t(uint8_t(png[at])) << 24) | (uint32_t(uint8_t(png[at + 1])) << 16) |
           (uint32_t(uint8_t(png[at + 2])) << 8) | uint32_t(uint8_t(png[at + 3]));
  };
  EXPECT_GE(be32(16), 64u);
  EXPECT_GE(be32(20), 64u);
}

TEST(Cli, UnwritableOutputIsAnError) {
  const Result r = run("render envs=1 size=16 out=/nonexistent-dir/grid.png");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_EQ(hands::test::count_lines(r.output), 1) << r.output;
}

TEST(Cli, TasksListsEveryTask) {
  const Result r = run("tasks");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("button-press"), std::string::npos);
  EXPECT_NE(r.output.find("observability high"), std::string::npos);
}

TEST(Cli, PlotComparesRuns) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "hands_cli_plot";
  fs::remove_all(dir);
  fs::create_directories(dir / "a");
  fs::create_directories(dir / "b");
  const std::string csv =
      "frame,step,episode,train_success,test_success,train_reward,test_reward\n"
      "10000,5000,20,0.25,0.1,50,40\n20000,10000,40,0.75,0.3,80,60\n";
  hands::write_file_atomic((dir / "a" / "eval.csv").string(), csv);
  hands::write_file_atomic((dir / "b" / "eval.csv").string(), csv);
  const std::string png = (dir / "cmp.png").string();
  Result r = run("plot runs=" + (dir / "a").string() + "," + (dir / "b").string() +
                 " labels=fp32,bf16 out=" + png);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_GT(fs::file_size(png), 1000u);
  // SVG by the file name; the training episodes need train.csv.
  const std::string svg = (dir / "cmp.svg").string();
  r = run("plot runs=" + (dir / "a").string() + " out=" + svg);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_NE(hands::read_file(svg).find("<svg"), std::string::npos);
  r = run("plot runs=" + (dir / "a").string() + " episodes=1 out=" + png);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("episodes: no train.csv"), std::string::npos) << r.output;
  hands::write_file_atomic((dir / "a" / "train.csv").string(), "frame,step,episode,episode_reward,success\n500,250,1,3,0\n");
  r = run("plot runs=" + (dir / "a").string() + " episodes=1 out=" + png);
  EXPECT_EQ(r.code, 0) << r.output;
  r = run("plot runs=" + (dir / "a").string() + " out=" + (dir / "cmp.jpg").string());
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_EQ(hands::test::count_lines(r.output), 1) << r.output;
  EXPECT_NE(r.output.find(".png or .svg"), std::string::npos) << r.output;
  // Missing run, wrong label count: one line naming the key, exit 2.
  r = run("plot runs=" + (dir / "nope").string() + " out=" + png);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("runs"), std::string::npos) << r.output;
  EXPECT_EQ(hands::test::count_lines(r.output), 1) << r.output;
  r = run("plot runs=" + (dir / "a").string() + " labels=x,y out=" + png);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.output.find("labels"), std::string::npos) << r.output;
}
