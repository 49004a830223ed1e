#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <vector>

#include "core/error.hpp"
#include "learn/replay/replay.hpp"

namespace hands::learn {

namespace {

// Frames whose every byte encodes (env, step): frame value = 10 * env + step (mod 256).
struct Feed {
  ReplayConfig c;
  std::vector<uint8_t> frames;
  std::vector<float> proprio, actions, rewards;
  std::vector<uint8_t> first;
  explicit Feed(const ReplayConfig& config)
      : c(config),
        frames(static_cast<size_t>(c.num_envs) * c.cameras * 3 * c.height * c.width),
        proprio(static_cast<size_t>(c.num_envs) * c.proprio_dim),
        actions(static_cast<size_t>(c.num_envs) * c.action_dim),
        rewards(c.num_envs),
        first(c.num_envs) {}
  // Env e's step t of an episode of length `len` (t counts from the episode's start).
  void fill(int t_global, int len) {
    const size_t frame = static_cast<size_t>(3) * c.height * c.width;
    for (int e = 0; e < c.num_envs; ++e) {
      const int t = t_global % (len + 1);
      first[e] = t == 0;
      for (int cam = 0; cam < c.cameras; ++cam) {
        std::fill_n(frames.data() + (static_cast<size_t>(e) * c.cameras + cam) * frame, frame,
                    static_cast<uint8_t>(10 * e + t + 100 * cam));
      }
      proprio[static_cast<size_t>(e) * c.proprio_dim] = static_cast<float>(t);
      actions[static_cast<size_t>(e) * c.action_dim] = static_cast<float>(t - 1);  // a_{t-1}
      rewards[e] = static_cast<float>(t);  // reward after a_{t-1}: r_{t-1} = t
    }
  }
};

std::string temp_path(const char* name) {
  return (std::filesystem::temp_directory_path() / name).string();
}

ReplayConfig small() {
  ReplayConfig c;
  c.capacity = 2 * 40;
  c.num_envs = 2;
  c.cameras = 2;
  c.height = c.width = 4;
  return c;
}

}  // namespace

TEST(Replay, StacksNStepAndEpisodeBoundaries) {
  const ReplayConfig c = small();
  Replay replay(c, temp_path("hands_replay_a.bin"));
  Feed feed(c);
  const int len = 10;  // steps after the first observation
  for (int t = 0; t < 22; ++t) {
    feed.fill(t, len);
    replay.add(feed.frames.data(), feed.proprio.data(), feed.actions.data(), feed.rewards.data(),
               feed.first.data());
  }
  Rng rng(1, 1);
  std::vector<ReplaySample> s(500);
  replay.sample(rng, 500, s.data());
  std::map<int64_t, int> seen;
  for (const auto& x : s) {
    const int t = static_cast<int>(x.seq % (len + 1));  // step within its episode
    ++seen[1000 * x.env + x.seq];
    // n-step within the episode: t + 3 <= len.
    ASSERT_LE(t + 3, len) << x.seq;
    EXPECT_EQ(replay.proprio(x.env, x.seq)[0], float(t));
    EXPECT_EQ(replay.action(x.env, x.seq)[0], float(t));  // a_t
    // r_t = t + 1, so R = (t+1) + g (t+2) + g^2 (t+3).
    const float g = c.discount;
    EXPECT_FLOAT_EQ(replay.nstep_reward(x.env, x.seq), float(t + 1) + g * float(t + 2) + g * g * float(t + 3));
    for (int cam = 0; cam < 2; ++cam) {
      for (int k = 0; k < 3; ++k) {
        const int want_t = std::max(0, t - (2 - k));  // first frame repeated before the start
        EXPECT_EQ(replay.stack_frame(x.env, x.seq, cam, k)[5], uint8_t(10 * x.env + want_t + 100 * cam));
      }
      EXPECT_EQ(replay.stack_frame(x.env, replay.next_seq(x.env, x.seq), cam, 2)[0],
                uint8_t(10 * x.env + t + 3 + 100 * cam));
    }
  }
  // Two episodes of 11 steps per env, 8 sampleable steps each (t + 3 <= 10): all drawn.
  EXPECT_EQ(seen.size(), 2u * 2u * 8u);
  EXPECT_FLOAT_EQ(replay.bootstrap_discount(), c.discount * c.discount * c.discount);
  // Time limits are not terminal: every sampled transition bootstraps.
  for (const auto& x : s) EXPECT_FLOAT_EQ(replay.discount(x.env, x.seq), replay.bootstrap_discount());
}

// Episodes the task ends (the cube suite's success): the n-step window stops at the terminal
// observation with discount 0, so the last actions before it are sampled too, and the terminal
// observation itself (no action) never starts a transition.
TEST(Replay, TerminalObservationsEndTheNStepWindow) {
  ReplayConfig c = small();
  c.num_envs = 1;
  Replay replay(c, temp_path("hands_replay_terminal.bin"));
  Feed feed(c);
  // Episodes of 7 observations (t = 0..6), the last one terminal, then one time-limited episode.
  std::vector<uint8_t> terminal(1, 0);
  for (int t = 0; t < 21; ++t) {
    feed.fill(t, 6);
    terminal[0] = t < 14 && t % 7 == 6;
    replay.add(feed.frames.data(), feed.proprio.data(), feed.actions.data(), feed.rewards.data(),
               feed.first.data(), terminal.data());
  }
  const float g = c.discount;
  std::map<int64_t, int> seen;
  Rng rng(3, 3);
  std::vector<ReplaySample> s(2000);
  replay.sample(rng, 2000, s.data());
  for (const auto& x : s) {
    const int t = static_cast<int>(x.seq % 7);
    ++seen[x.seq];
    ASSERT_LT(t, 6) << x.seq;  // never the terminal (or time-limit) step itself
    const bool terminal_episode = x.seq < 14;
    if (!terminal_episode) {
      ASSERT_LE(t + 3, 6) << x.seq;
      EXPECT_EQ(replay.next_seq(x.env, x.seq), x.seq + 3);
      EXPECT_FLOAT_EQ(replay.discount(x.env, x.seq), g * g * g);
      continue;
    }
    const int k = std::min(3, 6 - t);  // steps to the window's end
    EXPECT_EQ(replay.next_seq(x.env, x.seq), x.seq + k) << x.seq;
    float want = 0, gk = 1;
    for (int i = 0; i < k; ++i) want += gk * float(t + 1 + i), gk *= g;
    EXPECT_FLOAT_EQ(replay.nstep_reward(x.env, x.seq), want) << x.seq;
    EXPECT_FLOAT_EQ(replay.discount(x.env, x.seq), t + 3 >= 6 ? 0.f : g * g * g) << x.seq;
    EXPECT_EQ(replay.stack_frame(x.env, replay.next_seq(x.env, x.seq), 0, 2)[0], uint8_t(t + k));
  }
  // Terminal episodes: all 6 steps with an action (t = 0..5); the time-limited one: t = 0..3.
  EXPECT_EQ(seen.size(), 2u * 6u + 4u);
  EXPECT_TRUE(replay.terminal(0, 6));
  EXPECT_FALSE(replay.terminal(0, 5));
  EXPECT_FALSE(replay.terminal(0, 20));
}

TEST(Replay, RingOverwritesOldestAndReopens) {
  const ReplayConfig c = small();
  const std::string path = temp_path("hands_replay_b.bin");
  Replay::State state;
  {
    Replay replay(c, path);
    Feed feed(c);
    for (int t = 0; t < 100; ++t) {  // more than a ring of 40 per env
      feed.fill(t, 12);
      replay.add(feed.frames.data(), feed.proprio.data(), feed.actions.data(),
                 feed.rewards.data(), feed.first.data());
    }
    EXPECT_EQ(replay.size(), 80);
    Rng rng(2, 2);
    std::vector<ReplaySample> s(200);
    replay.sample(rng, 200, s.data());
    for (const auto& x : s) EXPECT_GE(x.seq, 100 - 40 + 2);
    state = replay.state();
  }
  Replay again(c, path, /*reopen=*/true);
  again.restore(state);
  EXPECT_EQ(again.size(), 80);
  EXPECT_EQ(again.proprio(1, 99)[0], float(99 % 13));
}

// The slack (issue 24): steps written after a checkpoint land outside the window it recorded, so
// a run killed before its next checkpoint finds every step it counts, and sampling (logical ring)
// is the same as without slack.
TEST(Replay, SlackKeepsTheCheckpointWindowAndSamplesAsWithout) {
  ReplayConfig c = small();  // 40 steps per env
  c.slack = 7;
  ReplayConfig plain = small();
  Replay with(c, temp_path("hands_replay_slack.bin")), without(plain, temp_path("hands_replay_noslack.bin"));
  Feed feed(c);
  auto add = [&](Replay& r, int t) {
    feed.fill(t, 12);
    r.add(feed.frames.data(), feed.proprio.data(), feed.actions.data(), feed.rewards.data(), feed.first.data());
  };
  for (int t = 0; t < 95; ++t) add(with, t), add(without, t);  // both rings wrapped twice
  const Replay::State checkpoint = with.state();
  EXPECT_EQ(with.size(), without.size());
  Rng r1(3, 1), r2(3, 1);
  std::vector<ReplaySample> a(300), b(300);
  with.sample(r1, 300, a.data());
  without.sample(r2, 300, b.data());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].env, b[i].env);
    ASSERT_EQ(a[i].seq, b[i].seq);
    EXPECT_EQ(with.stack_frame(a[i].env, a[i].seq, 1, 0)[3], without.stack_frame(b[i].env, b[i].seq, 1, 0)[3]);
    EXPECT_EQ(with.nstep_reward(a[i].env, a[i].seq), without.nstep_reward(b[i].env, b[i].seq));
  }
  // Every step the checkpoint counts, as it was then.
  auto snapshot = [&](const Replay& r) {
    std::vector<float> v;
    for (int e = 0; e < c.num_envs; ++e) {
      for (int64_t q = checkpoint.written[e] - r.ring(); q < checkpoint.written[e] - 1; ++q) {
        v.push_back(r.proprio(e, q)[0]);
        v.push_back(r.action(e, q)[0]);
        v.push_back(float(r.stack_frame(e, q, 0, 2)[0]));
        v.push_back(float(r.stack_frame(e, q, 1, 2)[7]));
        v.push_back(float(r.episode_first(e, q)));
      }
    }
    return v;
  };
  const std::vector<float> at_checkpoint = snapshot(with);
  // A run that goes on for `slack` steps and is killed: reopen and restore the checkpoint.
  for (int t = 95; t < 95 + 7; ++t) add(with, t), add(without, t);
  {
    Replay resumed(c, temp_path("hands_replay_slack.bin"), /*reopen=*/true);
    resumed.restore(checkpoint);
    EXPECT_TRUE(resumed.window_intact());
    EXPECT_EQ(snapshot(resumed), at_checkpoint);
    // Without slack the same 7 steps overwrote the window's 7 oldest steps.
    Replay resumed_plain(plain, temp_path("hands_replay_noslack.bin"), /*reopen=*/true);
    resumed_plain.restore(checkpoint);
    std::string why;
    EXPECT_FALSE(resumed_plain.window_intact(&why));
    EXPECT_NE(why.find("overwritten"), std::string::npos) << why;
  }
  // One step more than the slack reaches the window, and the check says so.
  add(with, 102);
  Replay late(c, temp_path("hands_replay_slack.bin"), /*reopen=*/true);
  late.restore(checkpoint);
  EXPECT_FALSE(late.window_intact());
  // The file's slack is the one used on reopen, whatever the config says.
  ReplayConfig other = c;
  other.slack = 0;
  Replay reopened(other, temp_path("hands_replay_slack.bin"), /*reopen=*/true);
  EXPECT_EQ(reopened.slack(), 7);
  // The cost: 7 more slots per env, of the size the 40 logical ones have.
  const uint64_t slot = (Replay::file_bytes(plain) - 4096) / (2 * 40);
  EXPECT_EQ(Replay::file_bytes(c) - Replay::file_bytes(plain), 2 * 7 * slot);
}

TEST(Replay, RefusesMismatchedOrTruncatedFile) {
  const ReplayConfig c = small();
  const std::string path = temp_path("hands_replay_c.bin");
  { Replay replay(c, path); }
  ReplayConfig other = c;
  other.height = 8;
  EXPECT_THROW(Replay(other, path, true), Error);
  std::filesystem::resize_file(path, 1000);
  EXPECT_THROW(Replay(c, path, true), Error);
  EXPECT_THROW(Replay(c, temp_path("hands_replay_missing.bin"), true), Error);
}

TEST(Replay, RefusesACapacityTheDiskCannotHold) {
  ReplayConfig c = small();
  c.capacity = int64_t{1} << 40;  // a trillion steps
  c.num_envs = 1;
  try {
    Replay replay(c, temp_path("hands_replay_huge.bin"));
    FAIL();
  } catch (const ArgError& e) {
    EXPECT_EQ(e.key(), "replay_capacity");
  }
  EXPECT_FALSE(std::filesystem::exists(temp_path("hands_replay_huge.bin")));
}

TEST(Replay, FourHundredThousandTwoCameraStepsAreBudgeted) {
  ReplayConfig c;
  c.capacity = 400000;
  const double gib = double(Replay::file_bytes(c)) / (1024.0 * 1024.0 * 1024.0);
  EXPECT_GT(gib, 15.0);
  EXPECT_LT(gib, 17.0);
  EXPECT_NE(replay_budget(c, "/tmp").find("GiB"), std::string::npos);
}

}  // namespace hands::learn
