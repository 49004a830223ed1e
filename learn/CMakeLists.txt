# hands::learn — the learner: kernels (scalar reference + AVX2 + AVX-512 + AVX-512-BF16 + AMX,
# chosen at run time) and layers with explicit forward/backward.
add_library(hands_learn
  kernels/dispatch.cpp
  kernels/reference.cpp
  kernels/avx2.cpp
  kernels/avx512.cpp
  kernels/avx512bf16.cpp
  kernels/winograd_avx512bf16.cpp
  kernels/amx.cpp
  kernels/conv.cpp
  kernels/winograd.cpp
  kernels/linear.cpp
  kernels/elementwise.cpp
  kernels/optim.cpp
  kernels/augment.cpp
  kernels/profile.cpp
  kernels/resnet_kernels.cpp
  kernels/resnet_reference.cpp
  kernels/resnet_avx2.cpp
  kernels/resnet_avx512.cpp
  kernels/resnet_avx512bf16.cpp
  nn/params.cpp
  nn/layers.cpp
  nn/resnet.cpp
  nn/squashed_gaussian.cpp
  replay/replay.cpp
  replay/demos.cpp
  agents/drqv2.cpp
  agents/learner.cpp
  agents/drq.cpp
  agents/dac.cpp
)
add_library(hands::learn ALIAS hands_learn)
target_link_libraries(hands_learn PUBLIC hands::core Eigen3::Eigen TBB::tbb PRIVATE hands_options)

# ISA flags on the translation units that need them only (never on the whole build).
set_source_files_properties(kernels/avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
set_source_files_properties(kernels/avx512.cpp PROPERTIES
  COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq;-mavx2;-mfma")
set_source_files_properties(kernels/avx512bf16.cpp kernels/winograd_avx512bf16.cpp PROPERTIES
  COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq;-mavx512bf16;-mavx2;-mfma")
# AMX: compiled everywhere, run only where dispatch.cpp's probe (CPUID, arch_prctl, self-check)
# allows it.
set_source_files_properties(kernels/amx.cpp PROPERTIES
  COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq;-mavx512bf16;-mavx2;-mfma;-mamx-tile;-mamx-bf16")
# The ResNet kernels (issue 16): the same flags as avx2.cpp / avx512.cpp.
set_source_files_properties(kernels/resnet_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
set_source_files_properties(kernels/resnet_avx512.cpp PROPERTIES
  COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq;-mavx2;-mfma")
set_source_files_properties(kernels/resnet_avx512bf16.cpp PROPERTIES
  COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq;-mavx512bf16;-mavx2;-mfma")
