// The AMX kernels (learn/kernels/amx.cpp) run here on a software model of the tile unit, so
// their indexing, padding and tiling are tested on machines without AMX (like the one they were
// written on): this file compiles amx.cpp a second time with the tile intrinsics replaced by the
// model below, builds a table from it (the avx512bf16 table with the emulated products) and
// compares every bf16 product with the avx512bf16 table's. Both round the same operands, so they
// may differ only by fp32 summation order: |amx - avx512bf16| <= 2 gamma_K S + 2^-23 |value|
// (test_bf16.cpp's notation; S = sum |x||w| from the reference on absolute values).
//
// What this does not test: the hardware itself (TDPBF16PS's own rounding, the tile
// configuration and Linux's permission); dispatch.cpp's self-check covers those on first use.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <immintrin.h>

#include "learn/kernels/driver_util.hpp"
#include "learn/kernels/kernels.hpp"
#include "tests/learn/test_util.hpp"

// ---- the tile model -------------------------------------------------------------------------

namespace hands::kernels::amx_model {

// Eight tiles of 16 rows x 64 bytes (what amx.cpp's configuration asks for), per thread.
struct TileFile {
  alignas(64) unsigned char t[8][16 * 64];
  bool configured = false;
};
inline thread_local TileFile tiles;

struct Config {
  uint8_t palette_id, start_row, reserved[14];
  uint16_t colsb[16];
  uint8_t rows[16];
};

inline void loadconfig(const void* p) {
  Config c;
  std::memcpy(&c, p, sizeof c);
  bool ok = c.palette_id == 1 && c.start_row == 0;
  for (int i = 0; i < 8; ++i) ok = ok && c.colsb[i] == 64 && c.rows[i] == 16;
  if (!ok) throw std::logic_error("amx model: unexpected tile configuration");
  tiles.configured = true;
}
inline void release() { tiles.configured = false; }
inline void check(int t) {
  if (!tiles.configured || t < 0 || t > 7) throw std::logic_error("amx model: tile used unconfigured");
}
inline void zero(int t) {
  check(t);
  std::memset(tiles.t[t], 0, sizeof tiles.t[t]);
}
inline void load(int t, const void* base, long stride) {
  check(t);
  for (int r = 0; r < 16; ++r) std::memcpy(tiles.t[t] + r * 64, static_cast<const char*>(base) + r * stride, 64);
}
inline void store(int t, void* base, long stride) {
  check(t);
  for (int r = 0; r < 16; ++r) std::memcpy(static_cast<char*>(base) + r * stride, tiles.t[t] + r * 64, 64);
}
inline float bf16_to_float(const unsigned char* p) {
  uint16_t h;
  std::memcpy(&h, p, 2);
  const uint32_t u = static_cast<uint32_t>(h) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
// C (16 x 16 fp32) += A (16 rows x 32 bf16) . B (16 rows of 16 bf16 pairs), pair by pair.
inline void dpbf16ps(int c, int a, int b) {
  check(c);
  check(a);
  check(b);
  for (int m = 0; m < 16; ++m) {
    for (int n = 0; n < 16; ++n) {
      float acc;
      std::memcpy(&acc, tiles.t[c] + m * 64 + n * 4, 4);
      for (int k = 0; k < 16; ++k) {
        const unsigned char* ap = tiles.t[a] + m * 64 + k * 4;
        const unsigned char* bp = tiles.t[b] + k * 64 + n * 4;
        acc += bf16_to_float(ap) * bf16_to_float(bp) + bf16_to_float(ap + 2) * bf16_to_float(bp + 2);
      }
      std::memcpy(tiles.t[c] + m * 64 + n * 4, &acc, 4);
    }
  }
}

}  // namespace hands::kernels::amx_model

#undef _tile_loadd
#undef _tile_stored
#undef _tile_zero
#undef _tile_dpbf16ps
#define _tile_loadconfig(p) ::hands::kernels::amx_model::loadconfig(p)
#define _tile_release() ::hands::kernels::amx_model::release()
#define _tile_loadd(t, base, stride) ::hands::kernels::amx_model::load(t, base, stride)
#define _tile_stored(t, base, stride) ::hands::kernels::amx_model::store(t, base, static_cast<long>(stride))
#define _tile_zero(t) ::hands::kernels::amx_model::zero(t)
#define _tile_dpbf16ps(c, a, b) ::hands::kernels::amx_model::dpbf16ps(c, a, b)
#define fill_amx_table fill_amx_model_table
// amx.cpp itself, with the model in place of the tile instructions (and its fill function
// renamed so it does not clash with the real one in hands::learn).
#include "learn/kernels/amx.cpp"
#undef fill_amx_table

// ---- tests ----------------------------------------------------------------------------------

namespace hands::kernels {
namespace {

using test::random_u8;
using test::random_vec;

const Table& model_table() {
  static const Table t = [] {
    Table m{};
    fill_amx_model_table(m);
    return m;
  }();
  return t;
}

std::vector<float> abs_of(std::vector<float> v) {
  for (float& x : v) x = std::fabs(x);
  return v;
}

void expect_close(const std::vector<float>& got, const std::vector<float>& want,
                  const std::vector<float>& s, double k, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  const double g = 2.0 * k * 0x1p-24 / (1.0 - k * 0x1p-24);
  for (size_t i = 0; i < got.size(); ++i) {
    const double bound = g * s[i] + 0x1p-23 * std::fabs(want[i]) + 1e-30;
    ASSERT_LE(std::fabs(static_cast<double>(got[i]) - want[i]), bound)
        << what << " [" << i << "] amx " << got[i] << " vs avx512bf16 " << want[i];
  }
}

TEST(AmxModel, ConvolutionsMatchAvx512Bf16) {
  if (!isa_supported(Isa::avx512bf16)) GTEST_SKIP() << "no AVX512_BF16 to compare with";
  const Table& amx = model_table();
  const Table& bf = table_for(Isa::avx512bf16);
  const Table& ref = table_for(Isa::reference);
  EXPECT_EQ(amx.isa, Isa::amx);
  EXPECT_TRUE(bf16_supported(amx));
  struct S {
    int ih, iw, cin, cout, stride, batch;
  };
  // DrQ-v2's first two layers (batch 2, 1), then odd channel counts, widths below 16 pixels,
  // Cout below / above one 16-column tile, stride 2 with Cin 9, odd batches.
  for (const S& s : {S{84, 84, 9, 32, 2, 1}, S{41, 41, 32, 32, 1, 2}, S{3, 3, 1, 1, 1, 1},
                     S{5, 7, 3, 5, 1, 2}, S{6, 40, 7, 33, 1, 1}, S{13, 17, 5, 17, 2, 3},
                     S{10, 27, 32, 32, 2, 1}, S{6, 21, 20, 9, 1, 3}, S{12, 19, 17, 31, 2, 5},
                     S{20, 20, 16, 48, 1, 2}}) {
    const Conv3x3Dims d = make_conv3x3_dims(s.ih, s.iw, s.cin, s.cout, s.stride);
    SCOPED_TRACE(std::to_string(s.ih) + "x" + std::to_string(s.iw) + "x" + std::to_string(s.cin) +
                 "->" + std::to_string(s.cout) + " s" + std::to_string(s.stride) + " b" +
                 std::to_string(s.batch));
    const size_t ni = static_cast<size_t>(s.batch) * s.ih * s.iw * s.cin;
    const size_t no = static_cast<size_t>(s.batch) * d.oh * d.ow * d.cout;
    const auto in = random_vec(ni, 51), w = random_vec(static_cast<size_t>(9) * s.cin * s.cout, 52, 0.3f);
    const auto bias = random_vec(static_cast<size_t>(s.cout), 53), dout = random_vec(no, 54);
    const auto in8 = random_u8(ni, 55);
    std::vector<float> in8f(ni);
    for (size_t i = 0; i < ni; ++i) in8f[i] = std::fabs(static_cast<float>(in8[i]) / 255.0f - 0.5f);
    std::vector<float> r[2][5];
    for (int t = 0; t < 2; ++t) {
      const Table& k = t ? bf : amx;
      ConvWorkspace ws(d, s.batch);
      r[t][0].assign(no, 0.0f);
      r[t][1].assign(no, 0.0f);
      r[t][2].assign(ni, 0.0f);
      r[t][3].assign(w.size() + bias.size(), 0.25f);
      r[t][4].assign(w.size() + bias.size(), 0.0f);
      conv3x3_forward(r[t][0].data(), in.data(), w.data(), bias.data(), d, s.batch, true, k, Precision::bf16);
      conv3x3_forward_u8(r[t][1].data(), in8.data(), w.data(), nullptr, d, s.batch, false, k, Precision::bf16);
      conv3x3_backward_input(r[t][2].data(), dout.data(), w.data(), d, s.batch, ws, k, Precision::bf16);
      conv3x3_backward_weight(r[t][3].data(), r[t][3].data() + w.size(), in.data(), dout.data(), d,
                              s.batch, ws, k, Precision::bf16);
      conv3x3_backward_weight_u8(r[t][4].data(), r[t][4].data() + w.size(), in8.data(), dout.data(), d,
                                 s.batch, ws, k, Precision::bf16);
    }
    const auto aw = abs_of(w), ai = abs_of(in), ag = abs_of(dout);
    std::vector<float> s_fwd(no), s_fwd8(no), s_din(ni), s_dw(w.size() + bias.size(), 0.0f),
        s_dw8(w.size() + bias.size(), 0.0f);
    ConvWorkspace ws(d, s.batch);
    conv3x3_forward(s_fwd.data(), ai.data(), aw.data(), nullptr, d, s.batch, false, ref);
    conv3x3_forward(s_fwd8.data(), in8f.data(), aw.data(), nullptr, d, s.batch, false, ref);
    conv3x3_backward_input(s_din.data(), ag.data(), aw.data(), d, s.batch, ws, ref);
    conv3x3_backward_weight(s_dw.data(), s_dw.data() + w.size(), ai.data(), ag.data(), d, s.batch, ws, ref);
    conv3x3_backward_weight(s_dw8.data(), s_dw8.data() + w.size(), in8f.data(), ag.data(), d, s.batch, ws, ref);
    // The bias entries of s_dw hold sum |dout|, a valid scale for db's fp32 sums too.
    expect_close(r[0][0], r[1][0], s_fwd, 9.0 * d.cin + 1, "forward");
    expect_close(r[0][1], r[1][1], s_fwd8, 9.0 * d.cin, "forward u8");
    expect_close(r[0][2], r[1][2], s_din, 9.0 * d.cout, "input gradient");
    const double kw = static_cast<double>(s.batch) * d.oh * d.ow;
    expect_close(r[0][3], r[1][3], s_dw, kw, "weight gradient");
    expect_close(r[0][4], r[1][4], s_dw8, kw, "weight gradient u8");
  }
}

TEST(AmxModel, LinearMatchesAvx512Bf16) {
  if (!isa_supported(Isa::avx512bf16)) GTEST_SKIP() << "no AVX512_BF16 to compare with";
  const Table& amx = model_table();
  const Table& bf = table_for(Isa::avx512bf16);
  const Table& ref = table_for(Isa::reference);
  struct S {
    int batch, k, n;
  };
  for (const S& s : {S{37, 2100, 50}, S{40, 116, 64}, S{33, 200, 1}, S{1, 1, 1}, S{1, 7, 3},
                     S{3, 17, 5}, S{17, 33, 17}, S{65, 31, 33}, S{16, 64, 16}, S{5, 4100, 20}}) {
    SCOPED_TRACE(std::to_string(s.batch) + "x" + std::to_string(s.k) + "->" + std::to_string(s.n));
    const auto x = random_vec(static_cast<size_t>(s.batch) * s.k, 61);
    const auto w = random_vec(static_cast<size_t>(s.n) * s.k, 62, 0.1f);
    const auto b = random_vec(static_cast<size_t>(s.n), 63);
    const auto dy = random_vec(static_cast<size_t>(s.batch) * s.n, 64);
    std::vector<float> r[2][3];
    for (int t = 0; t < 2; ++t) {
      const Table& k = t ? bf : amx;
      r[t][0].assign(dy.size(), 0.0f);
      r[t][1].assign(x.size(), 0.0f);
      r[t][2].assign(w.size(), 0.5f);
      linear_forward(r[t][0].data(), x.data(), w.data(), b.data(), s.batch, s.k, s.n, k, Precision::bf16);
      linear_backward(r[t][1].data(), r[t][2].data(), nullptr, dy.data(), x.data(), w.data(), s.batch,
                      s.k, s.n, k, Precision::bf16);
    }
    const auto ax = abs_of(x), aw = abs_of(w), ag = abs_of(dy);
    std::vector<float> s_y(dy.size()), s_dx(x.size()), s_dw(w.size(), 0.0f);
    linear_forward(s_y.data(), ax.data(), aw.data(), nullptr, s.batch, s.k, s.n, ref);
    linear_backward(s_dx.data(), s_dw.data(), nullptr, ag.data(), ax.data(), aw.data(), s.batch, s.k,
                    s.n, ref);
    expect_close(r[0][0], r[1][0], s_y, s.k + 1.0, "forward");
    expect_close(r[0][1], r[1][1], s_dx, s.n, "input gradient");
    expect_close(r[0][2], r[1][2], s_dw, s.batch + 1.0, "weight gradient");
  }
}

// The first-use self-check dispatch.cpp runs before picking AMX: passes on the modelled AMX
// kernels, names the product when one is wrong.
TEST(AmxModel, SelfCheckPassesAndCatchesABrokenProduct) {
  if (!isa_supported(Isa::avx512bf16)) GTEST_SKIP() << "no AVX512_BF16 to compare with";
  const Table& bf = table_for(Isa::avx512bf16);
  EXPECT_EQ(detail::bf16_self_check(model_table(), bf), "");
  Table broken = model_table();
  broken.linear_fwd_bf16 = [](float*, const uint16_t*, int, const uint16_t*, int, int, int, int) {};
  EXPECT_NE(detail::bf16_self_check(broken, bf).find("linear forward"), std::string::npos);
  broken = model_table();
  broken.conv3x3_wgrad_bf16 = [](float* dw, const uint32_t*, const uint32_t*, const Conv3x3Dims& d,
                                 uint32_t*) { dw[9 * d.cin * d.cout - 1] += 1.0f; };
  EXPECT_NE(detail::bf16_self_check(broken, bf).find("conv weight gradient"), std::string::npos);
}

}  // namespace
}  // namespace hands::kernels
