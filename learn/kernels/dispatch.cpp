// CPUID-based choice of the kernel table, once per process.
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/error.hpp"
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
  }
  return "?";
}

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
             __builtin_cpu_supports("avx512bf16");
  }
  return false;
}

Isa best_isa() {
  if (isa_supported(Isa::avx512)) return Isa::avx512;
  if (isa_supported(Isa::avx2)) return Isa::avx2;
  return Isa::reference;
}

Isa parse_isa(const char* name) {
  for (Isa isa : {Isa::reference, Isa::avx2, Isa::avx512, Isa::avx512bf16}) {
    if (std::strcmp(name, isa_name(isa)) == 0) return isa;
  }
  throw Error(std::string("HANDS_KERNELS: unknown kernel set '") + name +
              "' (expected reference, avx2, avx512 or avx512bf16)");
}

namespace {

struct Tables {
  Table ref{}, avx2{}, avx512{}, avx512bf16{};
  Tables() {
    fill_reference_table(ref);
    fill_avx2_table(avx2);
    fill_avx512_table(avx512);
    fill_avx512bf16_table(avx512bf16);
  }
};

const Tables& tables() {
  static const Tables t;
  return t;
}

const Table& pick_process_table() {
  const char* env = std::getenv("HANDS_KERNELS");
  if (env && *env) return table_for(parse_isa(env));
  return table_for(best_isa());
}

}  // namespace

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
    case Isa::reference:
      break;
  }
  return tables().ref;
}

const Table& table() {
  static const Table& t = pick_process_table();
  return t;
}

}  // namespace hands::kernels
