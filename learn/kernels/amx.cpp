// AMX bf16 kernels (TDPBF16PS on 16 x 64-byte tiles), compiled with -mamx-tile -mamx-bf16 on top
// of the AVX-512-BF16 flags. The table is the avx512bf16 one (fp32 entries, bf16 conversions and
// packing) with the bf16 products replaced by tile code over the same operand formats
// (isa_table.hpp): every product here is C (16 x 16 fp32) += A (16 x 32 bf16) . B (16 pairs x 16).
//
// NOT EXECUTED on hardware: the machine this was written on (AMD EPYC, AVX512_BF16 but no AMX)
// cannot run tile instructions, so this is compiled (with -Werror) but has never run on a real
// tile unit. Its logic (indexing, padding, tiling) is tested on a software model of the tiles:
// tests/learn/test_amx_emulated.cpp compiles this file again with the tile intrinsics replaced.
// dispatch.cpp only picks it when CPUID reports AMX-TILE + AMX-BF16, Linux grants the tile data
// state, and a self-check against the avx512bf16 kernels passes on fixed inputs; otherwise it
// falls back with one stderr line.
// The code favours being obviously right over speed: one or two accumulator tiles at a time,
// results staged through a 16 x 16 buffer, B of the forward Linear transposed through a buffer.
#include <immintrin.h>

#include <cstddef>
#include <cstdint>

#include "learn/kernels/isa_table.hpp"

namespace hands::kernels {
namespace {

// Palette 1, tiles 0-7 all 16 rows x 64 bytes.
struct alignas(64) TileConfig {
  uint8_t palette_id;
  uint8_t start_row;
  uint8_t reserved[14];
  uint16_t colsb[16];
  uint8_t rows[16];
};

constexpr TileConfig make_config() {
  TileConfig c{};
  c.palette_id = 1;
  for (int t = 0; t < 8; ++t) {
    c.colsb[t] = 64;
    c.rows[t] = 16;
  }
  return c;
}
const TileConfig kConfig = make_config();

// GCC's tile loads are asm statements without a memory operand: a compiler barrier first makes
// sure every store to the buffer being loaded has been emitted.
#define HANDS_TILE_LOAD(tile, base, stride_bytes)        \
  do {                                                   \
    __asm__ volatile("" ::: "memory");                   \
    _tile_loadd(tile, base, static_cast<long>(stride_bytes)); \
  } while (0)

// The tile configuration for one call: loaded on entry, released on exit.
class Tiles {
 public:
  Tiles() {
    __asm__ volatile("" ::: "memory");
    _tile_loadconfig(&kConfig);
  }
  ~Tiles() { _tile_release(); }
  Tiles(const Tiles&) = delete;
  Tiles& operator=(const Tiles&) = delete;
};

inline int r16(int x) { return (x + 15) / 16 * 16; }
inline int min_int(int a, int b) { return a < b ? a : b; }

// ---- conv3x3 forward: 16 output pixels x 16 output channels per accumulator tile --------------

void conv3x3_fwd_bf16_amx(float* out, const uint16_t* in, const uint32_t* wp, const float* bias,
                          const Conv3x3Dims& d, int rows, bool relu) {
  const Tiles tiles;
  const int kp = r16((3 * d.cin + 1) / 2), coutp = r16(d.cout);
  const size_t xs = static_cast<size_t>(d.stride) * d.cin, row = static_cast<size_t>(d.iw) * d.cin;
  alignas(64) float c[16 * 16];
  for (int oy = 0; oy < rows; ++oy) {
    for (int px0 = 0; px0 < d.ow; px0 += 16) {
      // A rows: pixels px0 .. px0 + 15 (those past ow read the next pixels or the slack; their
      // results are dropped), 32 bf16 of the (kx, ci) run per K step.
      const uint16_t* a0 = in + static_cast<size_t>(oy) * d.stride * row + px0 * xs;
      for (int oc0 = 0; oc0 < d.cout; oc0 += 16) {
        _tile_zero(0);
        for (int ky = 0; ky < 3; ++ky) {
          for (int kc = 0; kc < kp / 16; ++kc) {
            HANDS_TILE_LOAD(1, a0 + ky * row + kc * 32, xs * 2);
            HANDS_TILE_LOAD(2, wp + (static_cast<size_t>(ky) * kp + kc * 16) * coutp + oc0,
                            coutp * 4);
            _tile_dpbf16ps(0, 1, 2);
          }
        }
        _tile_stored(0, c, 64);
        const int np = min_int(16, d.ow - px0), nc = min_int(16, d.cout - oc0);
        for (int p = 0; p < np; ++p) {
          float* o = out + (static_cast<size_t>(oy) * d.ow + px0 + p) * d.cout + oc0;
          for (int j = 0; j < nc; ++j) {
            const float v = c[p * 16 + j] + (bias ? bias[oc0 + j] : 0.0f);
            o[j] = relu && !(v > 0.0f) ? 0.0f : v;
          }
        }
      }
    }
  }
}

// ---- conv3x3 weight gradient of a sample pair -----------------------------------------------
// dw^T (Cout x run) per kernel row: A = dout pairs transposed (Cout rows, pixels along K),
// B = input pairs (pixels x 16 positions of the (kx, ci) run), K = 16 pixels of one output row.

void conv3x3_wgrad_bf16_amx(float* dw, const uint32_t* in, const uint32_t* dout,
                            const Conv3x3Dims& d, uint32_t* scratch) {
  const int coutp = r16(d.cout), owp = r16(d.ow), run = 3 * d.cin;
  // scratch (COUTP, OH, R16(OW)): dt[co][oy][ox] = dout[oy][ox][co], zero-padded.
  for (int co = 0; co < coutp; ++co) {
    for (int oy = 0; oy < d.oh; ++oy) {
      uint32_t* dst = scratch + (static_cast<size_t>(co) * d.oh + oy) * owp;
      for (int ox = 0; ox < owp; ++ox) {
        dst[ox] = co < d.cout && ox < d.ow
                      ? dout[(static_cast<size_t>(oy) * d.ow + ox) * d.cout + co]
                      : 0u;
      }
    }
  }
  const Tiles tiles;
  const size_t lda = static_cast<size_t>(d.oh) * owp * 4;  // bytes between dt rows (co)
  const size_t ldb = static_cast<size_t>(d.stride) * d.cin * 4;  // bytes between pixels
  alignas(64) float c[16 * 16];
  for (int ky = 0; ky < 3; ++ky) {
    for (int j0 = 0; j0 < run; j0 += 16) {
      for (int oc0 = 0; oc0 < d.cout; oc0 += 16) {
        _tile_zero(0);
        for (int oy = 0; oy < d.oh; ++oy) {
          const uint32_t* x = in + (static_cast<size_t>(oy * d.stride + ky) * d.iw) * d.cin + j0;
          for (int px0 = 0; px0 < owp; px0 += 16) {
            HANDS_TILE_LOAD(1, scratch + (static_cast<size_t>(oc0) * d.oh + oy) * owp + px0, lda);
            HANDS_TILE_LOAD(2, x + static_cast<size_t>(px0) * d.stride * d.cin, ldb);
            _tile_dpbf16ps(0, 1, 2);
          }
        }
        _tile_stored(0, c, 64);
        const int nc = min_int(16, d.cout - oc0), nj = min_int(16, run - j0);
        for (int co = 0; co < nc; ++co) {
          for (int j = 0; j < nj; ++j) {
            dw[(static_cast<size_t>(ky) * run + j0 + j) * d.cout + oc0 + co] += c[co * 16 + j];
          }
        }
      }
    }
  }
}

// ---- Linear -------------------------------------------------------------------------------

// Adds (or stores) the valid nr x nc corner of a staged 16 x 16 tile into y (row stride ldy).
inline void put(float* y, size_t ldy, const float* c, int nr, int nc, bool add) {
  for (int r = 0; r < nr; ++r) {
    for (int j = 0; j < nc; ++j) {
      y[r * ldy + j] = add ? y[r * ldy + j] + c[r * 16 + j] : c[r * 16 + j];
    }
  }
}

// y (rows, n) += x . w^T. B must be w^T as pairs: each 16 x 16 pair block of w (rows j, pairs t)
// is transposed through `bt` once per call and used for up to two 16-row tiles of x.
void linear_fwd_bf16_amx(float* y, const uint16_t* x, int ldx, const uint16_t* w, int ldw,
                         int rows, int k, int n) {
  const Tiles tiles;
  alignas(64) uint32_t bt[16 * 16];
  alignas(64) float c[16 * 16];
  for (int j0 = 0; j0 < n; j0 += 16) {
    for (int r0 = 0; r0 < rows; r0 += 32) {
      const bool two = r0 + 16 < rows;
      _tile_zero(0);
      _tile_zero(1);
      for (int kc = 0; kc < k / 32; ++kc) {
        for (int t = 0; t < 16; ++t) {
          for (int j = 0; j < 16; ++j) {
            uint32_t v;
            __builtin_memcpy(&v, w + static_cast<size_t>(j0 + j) * ldw + kc * 32 + 2 * t, 4);
            bt[t * 16 + j] = v;
          }
        }
        HANDS_TILE_LOAD(4, bt, 64);
        HANDS_TILE_LOAD(2, x + static_cast<size_t>(r0) * ldx + kc * 32, ldx * 2);
        _tile_dpbf16ps(0, 2, 4);
        if (two) {
          HANDS_TILE_LOAD(3, x + static_cast<size_t>(r0 + 16) * ldx + kc * 32, ldx * 2);
          _tile_dpbf16ps(1, 3, 4);
        }
      }
      const int nc = min_int(16, n - j0);
      _tile_stored(0, c, 64);
      put(y + static_cast<size_t>(r0) * n + j0, n, c, min_int(16, rows - r0), nc, true);
      if (two) {
        _tile_stored(1, c, 64);
        put(y + static_cast<size_t>(r0 + 16) * n + j0, n, c, min_int(16, rows - r0 - 16), nc,
            true);
      }
    }
  }
}

// out (rows, cols) [+]= a (rows of bf16 pairs, stride lda) . b (len / 2 rows of packed pairs,
// stride ldb) with B straight from memory: the loop both Linear backwards use (dx = dy . w
// overwrites, dw += dy^T . x accumulates). Two 16-row accumulator tiles per 16 columns.
void pair_product_amx(float* out, int ldo, const uint16_t* a, int lda, const uint32_t* b, int ldb,
                      int rows, int len, int cols, bool accumulate) {
  const Tiles tiles;
  alignas(64) float c[16 * 16];
  for (int c0 = 0; c0 < cols; c0 += 16) {
    for (int r0 = 0; r0 < rows; r0 += 32) {
      const bool two = r0 + 16 < rows;
      _tile_zero(0);
      _tile_zero(1);
      for (int kc = 0; kc < len / 32; ++kc) {
        HANDS_TILE_LOAD(4, b + static_cast<size_t>(kc) * 16 * ldb + c0, static_cast<size_t>(ldb) * 4);
        HANDS_TILE_LOAD(2, a + static_cast<size_t>(r0) * lda + kc * 32, static_cast<size_t>(lda) * 2);
        _tile_dpbf16ps(0, 2, 4);
        if (two) {
          HANDS_TILE_LOAD(3, a + static_cast<size_t>(r0 + 16) * lda + kc * 32,
                          static_cast<size_t>(lda) * 2);
          _tile_dpbf16ps(1, 3, 4);
        }
      }
      const int nc = min_int(16, cols - c0);
      _tile_stored(0, c, 64);
      put(out + static_cast<size_t>(r0) * ldo + c0, static_cast<size_t>(ldo), c, min_int(16, rows - r0),
          nc, accumulate);
      if (two) {
        _tile_stored(1, c, 64);
        put(out + static_cast<size_t>(r0 + 16) * ldo + c0, static_cast<size_t>(ldo), c,
            min_int(16, rows - r0 - 16), nc, accumulate);
      }
    }
  }
}

// dx (rows, k) = dy . w with B = wp (pairs of w's rows).
void linear_bwd_input_bf16_amx(float* dx, const uint16_t* dy, int ldy, const uint32_t* wp,
                               int ldw, int rows, int k, int n) {
  pair_product_amx(dx, k, dy, ldy, wp, ldw, rows, n, k, false);
}

// dw (n, cols) += dyt . x with B = xp (pairs of x's rows).
void linear_bwd_weight_bf16_amx(float* dw, int ldw, const uint16_t* dyt, int ldt,
                                const uint32_t* xp, int ldx, int rows, int n, int cols) {
  pair_product_amx(dw, ldw, dyt, ldt, xp, ldx, n, rows, cols, true);
}

// ---- peak -----------------------------------------------------------------------------------

// Four independent accumulator tiles fed by two A and two B tiles: 4 TDPBF16PS per iteration,
// 16 x 16 x 32 multiply-adds each.
double tdpbf16_peak_amx_4tiles(int64_t iters) {
  alignas(64) static const uint16_t kOnes[16 * 32] = {};  // zeros: the values do not matter
  const Tiles tiles;
  alignas(64) float c[16 * 16];
  _tile_zero(0);
  _tile_zero(1);
  _tile_zero(2);
  _tile_zero(3);
  HANDS_TILE_LOAD(4, kOnes, 64);
  HANDS_TILE_LOAD(5, kOnes, 64);
  HANDS_TILE_LOAD(6, kOnes, 64);
  HANDS_TILE_LOAD(7, kOnes, 64);
  for (int64_t i = 0; i < iters; ++i) {
    _tile_dpbf16ps(0, 4, 6);
    _tile_dpbf16ps(1, 4, 7);
    _tile_dpbf16ps(2, 5, 6);
    _tile_dpbf16ps(3, 5, 7);
  }
  _tile_stored(0, c, 64);
  volatile float sink = c[0];
  (void)sink;
  return 4.0 * 16 * 16 * 32 * 2 * static_cast<double>(iters);
}

#undef HANDS_TILE_LOAD

}  // namespace

void fill_amx_table(Table& t) {
  fill_avx512bf16_table(t);
  t.isa = Isa::amx;
  t.name = "amx";
  t.conv3x3_fwd_bf16 = conv3x3_fwd_bf16_amx;
  // No AMX bf16-output variant: the drivers run conv3x3_fwd_bf16 and round its result, so the
  // bf16 pipeline's bits stay the AMX forward's.
  t.conv3x3_fwd_bf16_out = nullptr;
  t.conv3x3_wgrad_bf16 = conv3x3_wgrad_bf16_amx;
  t.linear_fwd_bf16 = linear_fwd_bf16_amx;
  t.linear_bwd_input_bf16 = linear_bwd_input_bf16_amx;
  t.linear_bwd_weight_bf16 = linear_bwd_weight_bf16_amx;
  t.bf16_peak = tdpbf16_peak_amx_4tiles;
}

}  // namespace hands::kernels
