// CPUID-based choice of the kernel table, once per process; precision names; the AMX probe
// (CPUID, Linux tile permission, self-check against avx512bf16).
#include <cpuid.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "learn/kernels/driver_util.hpp"
#include "learn/kernels/kernels.hpp"

namespace hands::kernels {

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::reference:
      return "reference";
    case Isa::avx2:
      return "avx2";
    case Isa::avx512:
      return "avx512";
    case Isa::avx512bf16:
      return "avx512bf16";
    case Isa::amx:
      return "amx";
  }
  return "?";
}

namespace {

// Only the tables this CPU can run are filled: each fill function is compiled for its ISA, and
// the compiler is free to use that ISA's registers even to fill the table (g++ 12 writes the
// avx512 table with zmm stores), so calling it on a CPU without the ISA is SIGILL. An unfilled
// table stays all-null; table_for() refuses unsupported ISAs before anyone reads one.
struct Tables {
  Table ref{}, avx2{}, avx512{}, avx512bf16{}, amx{};
  Tables() {
    fill_reference_table(ref);
    if (isa_supported(Isa::avx2)) fill_avx2_table(avx2);
    if (isa_supported(Isa::avx512)) fill_avx512_table(avx512);
    if (isa_supported(Isa::avx512bf16)) {
      fill_avx512bf16_table(avx512bf16);
      // The AMX table is only code until probe_amx() has asked the kernel for the tiles and
      // checked it against avx512bf16; filling it runs no AMX instruction.
      fill_amx_table(amx);
    }
  }
};

const Tables& tables() {
  static const Tables t;
  return t;
}

// CPUID leaf 7 EDX: bit 22 AMX-BF16, bit 24 AMX-TILE.
bool cpu_has_amx() {
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (!__get_cpuid_count(7, 0, &a, &b, &c, &d)) return false;
  return ((d >> 22) & 1u) && ((d >> 24) & 1u);
}

// Max |a - b| over max |b| (0 for two zero arrays).
double rel_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double num = 0.0, den = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double e = std::fabs(static_cast<double>(a[i]) - b[i]);
    num = e > num || std::isnan(e) ? e : num;
    den = std::max(den, std::fabs(static_cast<double>(b[i])));
  }
  return den > 0.0 ? num / den : num;
}

}  // namespace

std::string detail::bf16_self_check(const Table& t, const Table& want) {
  auto vec = [](size_t n, uint32_t seed) {
    std::vector<float> v(n);
    for (size_t i = 0; i < n; ++i) {
      seed = seed * 1664525u + 1013904223u;
      v[i] = static_cast<float>(seed >> 8) / 8388608.0f - 1.0f;
    }
    return v;
  };
  constexpr double kTol = 1e-3;
  struct ConvCase {
    int ih, iw, cin, cout, stride, batch;
  };
  for (const ConvCase& c : {ConvCase{9, 21, 9, 32, 2, 3}, ConvCase{6, 19, 32, 32, 1, 2},
                            ConvCase{5, 7, 5, 20, 1, 1}}) {
    const Conv3x3Dims d = make_conv3x3_dims(c.ih, c.iw, c.cin, c.cout, c.stride);
    const size_t ni = static_cast<size_t>(c.batch) * c.ih * c.iw * c.cin;
    const size_t no = static_cast<size_t>(c.batch) * d.oh * d.ow * d.cout;
    const auto in = vec(ni, 1), w = vec(static_cast<size_t>(9) * c.cin * c.cout, 2);
    const auto bias = vec(static_cast<size_t>(c.cout), 3), dout = vec(no, 4);
    std::vector<uint8_t> in8(ni);
    for (size_t i = 0; i < ni; ++i) in8[i] = static_cast<uint8_t>((i * 2654435761u) >> 24);
    const std::string name = std::to_string(c.ih) + "x" + std::to_string(c.iw) + "x" +
                             std::to_string(c.cin) + "->" + std::to_string(c.cout);
    std::vector<float> r[2][5];
    for (int s = 0; s < 2; ++s) {
      const Table& k = s ? want : t;
      ConvWorkspace ws(d, c.batch);
      r[s][0].assign(no, 0.0f);
      r[s][1].assign(no, 0.0f);
      r[s][2].assign(ni, 0.0f);
      r[s][3].assign(w.size() + bias.size(), 0.0f);
      r[s][4].assign(w.size() + bias.size(), 0.0f);
      conv3x3_forward(r[s][0].data(), in.data(), w.data(), bias.data(), d, c.batch, true, k,
                      Precision::bf16);
      conv3x3_forward_u8(r[s][1].data(), in8.data(), w.data(), bias.data(), d, c.batch, false, k,
                         Precision::bf16);
      conv3x3_backward_input(r[s][2].data(), dout.data(), w.data(), d, c.batch, ws, k,
                             Precision::bf16);
      conv3x3_backward_weight(r[s][3].data(), r[s][3].data() + w.size(), in.data(), dout.data(), d,
                              c.batch, ws, k, Precision::bf16);
      conv3x3_backward_weight_u8(r[s][4].data(), r[s][4].data() + w.size(), in8.data(),
                                 dout.data(), d, c.batch, ws, k, Precision::bf16);
    }
    const char* what[5] = {"conv forward", "conv forward u8", "conv input gradient",
                           "conv weight gradient", "conv weight gradient u8"};
    for (int i = 0; i < 5; ++i) {
      const double e = rel_diff(r[0][i], r[1][i]);
      if (!(e <= kTol)) return std::string(what[i]) + " " + name + " off by " + std::to_string(e);
    }
  }
  struct LinCase {
    int batch, k, n;
  };
  for (const LinCase& c : {LinCase{19, 70, 21}, LinCase{33, 40, 1}, LinCase{5, 2100, 50}}) {
    const auto x = vec(static_cast<size_t>(c.batch) * c.k, 5);
    const auto w = vec(static_cast<size_t>(c.n) * c.k, 6), b = vec(static_cast<size_t>(c.n), 7);
    const auto dy = vec(static_cast<size_t>(c.batch) * c.n, 8);
    std::vector<float> r[2][3];
    for (int s = 0; s < 2; ++s) {
      const Table& k = s ? want : t;
      r[s][0].assign(dy.size(), 0.0f);
      r[s][1].assign(x.size(), 0.0f);
      r[s][2].assign(w.size(), 0.0f);
      linear_forward(r[s][0].data(), x.data(), w.data(), b.data(), c.batch, c.k, c.n, k,
                     Precision::bf16);
      linear_backward(r[s][1].data(), r[s][2].data(), nullptr, dy.data(), x.data(), w.data(),
                      c.batch, c.k, c.n, k, Precision::bf16);
    }
    const char* what[3] = {"linear forward", "linear input gradient", "linear weight gradient"};
    const std::string name = std::to_string(c.batch) + "x" + std::to_string(c.k) + "->" +
                             std::to_string(c.n);
    for (int i = 0; i < 3; ++i) {
      const double e = rel_diff(r[0][i], r[1][i]);
      if (!(e <= kTol)) return std::string(what[i]) + " " + name + " off by " + std::to_string(e);
    }
  }
  return "";
}

namespace {

// CPUID, then the tile-data permission (asked once per process), then the self-check. Prints one
// line to stderr when the CPU has AMX but it cannot be used.
bool probe_amx() {
  if (!cpu_has_amx()) return false;
  if (!isa_supported(Isa::avx512bf16)) {
    std::fprintf(stderr, "hands kernels: AMX without AVX512_BF16: not using AMX\n");
    return false;
  }
  constexpr long kArchReqXcompPerm = 0x1023, kXfeatureXtiledata = 18;
  if (syscall(SYS_arch_prctl, kArchReqXcompPerm, kXfeatureXtiledata) != 0) {
    std::fprintf(stderr,
                 "hands kernels: AMX present but Linux refused the tile data state "
                 "(arch_prctl ARCH_REQ_XCOMP_PERM: %s); using avx512bf16\n",
                 std::strerror(errno));
    return false;
  }
  const std::string bad = detail::bf16_self_check(tables().amx, tables().avx512bf16);
  if (!bad.empty()) {
    std::fprintf(stderr, "hands kernels: AMX self-check failed (%s); using avx512bf16\n",
                 bad.c_str());
    return false;
  }
  return true;
}

const Table& pick_process_table() {
  const char* env = std::getenv("HANDS_KERNELS");
  if (env && *env) return table_for(parse_isa(env));
  return table_for(best_isa());
}

}  // namespace

bool isa_supported(Isa isa) {
  // libgcc's CPU model also checks that the OS saves the ymm/zmm state (XGETBV).
  switch (isa) {
    case Isa::reference:
      return true;
    case Isa::avx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case Isa::avx512:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx2") &&
             __builtin_cpu_supports("fma");
    case Isa::avx512bf16:
      return isa_supported(Isa::avx512) && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bf16");
    case Isa::amx: {
      static const bool ok = probe_amx();
      return ok;
    }
  }
  return false;
}

Isa best_isa() {
  for (Isa isa : {Isa::amx, Isa::avx512bf16, Isa::avx512, Isa::avx2}) {
    if (isa_supported(isa)) return isa;
  }
  return Isa::reference;
}

Isa parse_isa(const char* name) {
  for (Isa isa : {Isa::reference, Isa::avx2, Isa::avx512, Isa::avx512bf16, Isa::amx}) {
    if (std::strcmp(name, isa_name(isa)) == 0) return isa;
  }
  throw Error(std::string("HANDS_KERNELS: unknown kernel set '") + name +
              "' (expected reference, avx2, avx512, avx512bf16 or amx)");
}

const Table& table_for(Isa isa) {
  if (!isa_supported(isa)) {
    throw Error(std::string("HANDS_KERNELS: this CPU does not support the '") + isa_name(isa) +
                "' kernels (best available: " + isa_name(best_isa()) + ")");
  }
  switch (isa) {
    case Isa::avx2:
      return tables().avx2;
    case Isa::avx512:
      return tables().avx512;
    case Isa::avx512bf16:
      return tables().avx512bf16;
    case Isa::amx:
      return tables().amx;
    case Isa::reference:
      break;
  }
  return tables().ref;
}

const Table& table() {
  static const Table& t = pick_process_table();
  return t;
}

const char* precision_name(Precision p) { return p == Precision::bf16 ? "bf16" : "fp32"; }

Precision parse_precision(const char* name) {
  if (std::strcmp(name, "fp32") == 0) return Precision::fp32;
  if (std::strcmp(name, "bf16") == 0) return Precision::bf16;
  throw Error(std::string("precision: unknown value '") + name + "' (expected fp32 or bf16)");
}

bool bf16_supported(const Table& k) {
  return k.to_bf16 && k.u8_to_bf16 && k.pack_pairs && k.pack_pairs_u8 && k.conv3x3_fwd_bf16 &&
         k.conv3x3_wgrad_bf16 && k.linear_fwd_bf16 && k.linear_bwd_input_bf16 &&
         k.linear_bwd_weight_bf16 && k.sum_rows;
}

void detail::require_bf16(const Table& k, const char* what) {
  if (bf16_supported(k)) return;
  throw Error(std::string(what) + ": Precision::bf16 needs bf16 kernels, which the '" + k.name +
              "' kernel table does not have (bf16 needs AVX512_BF16 or AMX: the avx512bf16 or amx "
              "table)");
}

}  // namespace hands::kernels
