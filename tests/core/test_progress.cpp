// The progress line: in a log (not a terminal) at most one plain line per every_log_seconds, so a
// Slurm log of a 4-day run is not a line a second; forced updates (an evaluation) always print.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "core/progress.hpp"

namespace hands {

TEST(Progress, PlainLinesAtMostOncePerLogInterval) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p(0.0, f, 60.0);
    EXPECT_FALSE(p.interactive());
    p.update("first");
    p.update("second");  // within the minute: dropped
    p.update("third");
    p.update("evaluation", true);
  }
  std::rewind(f);
  std::string text;
  char buf[256];
  while (std::fgets(buf, sizeof(buf), f)) text += buf;
  std::fclose(f);
  EXPECT_NE(text.find("] first\n"), std::string::npos) << text;
  EXPECT_EQ(text.find("second"), std::string::npos) << text;
  EXPECT_EQ(text.find("third"), std::string::npos) << text;
  EXPECT_NE(text.find("] evaluation\n"), std::string::npos) << text;
}

}  // namespace hands
