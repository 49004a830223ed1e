// AVX-512F instantiation of the ResNet microkernels (compiled with the AVX-512 flags; see
// learn/CMakeLists.txt).
#include "learn/kernels/resnet_table.hpp"

#include "learn/kernels/avx512_traits.hpp"
#include "learn/kernels/resnet_impl.hpp"

namespace hands::kernels {

void fill_res_avx512(ResTable& t) { fill_res_simd<Avx512>(t, Isa::avx512); }

}  // namespace hands::kernels
