// Counter-based random numbers (Philox-4x32-10): a stream is a (key, counter) pair, so any
// env, sample or step can draw its numbers without shared state and independently of threads.
#pragma once
#include <array>
#include <cmath>
#include <cstdint>

namespace hands {

// One Philox-4x32 block: 10 rounds over a 128-bit counter with a 64-bit key.
inline std::array<uint32_t, 4> philox4x32(std::array<uint32_t, 4> ctr, std::array<uint32_t, 2> key) {
  constexpr uint32_t kM0 = 0xD2511F53u, kM1 = 0xCD9E8D57u;
  constexpr uint32_t kW0 = 0x9E3779B9u, kW1 = 0xBB67AE85u;
  for (int round = 0; round < 10; ++round) {
    const uint64_t p0 = uint64_t{kM0} * ctr[0];
    const uint64_t p1 = uint64_t{kM1} * ctr[2];
    ctr = {static_cast<uint32_t>(p1 >> 32) ^ ctr[1] ^ key[0], static_cast<uint32_t>(p1),
           static_cast<uint32_t>(p0 >> 32) ^ ctr[3] ^ key[1], static_cast<uint32_t>(p0)};
    key[0] += kW0;
    key[1] += kW1;
  }
  return ctr;
}

// A sequential stream over Philox blocks. Its whole state is (key, counter, buffer index), so it
// can be saved in a checkpoint as four integers.
class Rng {
 public:
  Rng() = default;
  // `seed` names the run, `stream` the consumer (env index, sampler id, ...).
  Rng(uint64_t seed, uint64_t stream) { reseed(seed, stream); }

  void reseed(uint64_t seed, uint64_t stream) {
    key_ = {static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32)};
    stream_ = stream;
    counter_ = 0;
    index_ = 4;
  }

  uint32_t next_u32() {
    if (index_ == 4) {
      block_ = philox4x32({static_cast<uint32_t>(counter_), static_cast<uint32_t>(counter_ >> 32),
                           static_cast<uint32_t>(stream_), static_cast<uint32_t>(stream_ >> 32)},
                          key_);
      ++counter_;
      index_ = 0;
    }
    return block_[index_++];
  }

  // Uniform in [0, 1) with 24 bits of resolution.
  float uniform() { return static_cast<float>(next_u32() >> 8) * (1.0f / 16777216.0f); }
  // Uniform in [0, 1) with 53 bits of resolution.
  double uniform_double() {
    const uint64_t hi = next_u32() >> 5, lo = next_u32() >> 6;
    return static_cast<double>(hi * 67108864ull + lo) * (1.0 / 9007199254740992.0);
  }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform_double(); }
  // Standard normal by Box-Muller (one value per call; the pair's second value is dropped so
  // the state stays four integers).
  float normal() {
    const double u1 = 1.0 - uniform_double();  // (0, 1]
    const double u2 = uniform_double();
    return static_cast<float>(std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2));
  }
  // Integer in [0, n).
  uint32_t below(uint32_t n) { return static_cast<uint32_t>((uint64_t{next_u32()} * n) >> 32); }

  struct State {
    uint64_t seed, stream, counter;
    uint32_t index;
  };
  State state() const {
    return {uint64_t{key_[0]} | (uint64_t{key_[1]} << 32), stream_, counter_, index_};
  }
  void set_state(const State& s) {
    reseed(s.seed, s.stream);
    counter_ = s.counter;
    index_ = 4;
    // Recreate the buffered block so the stream continues exactly where it stopped.
    if (s.index < 4 && s.counter > 0) {
      counter_ = s.counter - 1;
      next_u32();
      index_ = s.index;
    }
  }

 private:
  std::array<uint32_t, 2> key_{};
  uint64_t stream_ = 0;
  uint64_t counter_ = 0;
  std::array<uint32_t, 4> block_{};
  uint32_t index_ = 4;
};

}  // namespace hands
