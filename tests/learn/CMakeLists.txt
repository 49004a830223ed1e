hands_test(test_learn
  SOURCES test_conv.cpp test_kernels.cpp test_gradcheck.cpp test_layers.cpp test_bf16.cpp
    test_winograd.cpp test_pipeline.cpp
    test_amx_emulated.cpp
  LIBS hands::learn)

# The whole suite once more with the process table forced to the scalar reference (the SIMD
# variants are compared against it explicitly inside the suite on every ISA the CPU has).
add_test(NAME test_learn_reference_path COMMAND test_learn)
set_tests_properties(test_learn_reference_path PROPERTIES ENVIRONMENT HANDS_KERNELS=reference
  TIMEOUT 600)

hands_test(test_replay SOURCES test_replay.cpp LIBS hands::learn)
hands_test(test_agent SOURCES test_agent.cpp LIBS hands::learn)
hands_test(test_golden SOURCES test_golden.cpp LIBS hands_tools_lib)
# DrQ (SAC): finite differences, golden PyTorch update (tools/golden/drq_update.py), determinism.
hands_test(test_drq SOURCES test_drq.cpp LIBS hands_tools_lib)

# The golden PyTorch update with Winograd F(4x4) for convs 2-4 named explicitly (the default
# since issue 13; gradient tolerance scaled as test_golden.cpp explains), and once more with the
# direct convolutions.
add_test(NAME test_golden_winograd COMMAND test_golden --gtest_filter=Golden.*)
set_tests_properties(test_golden_winograd PROPERTIES ENVIRONMENT HANDS_CONV=winograd TIMEOUT 600)
add_test(NAME test_golden_direct COMMAND test_golden --gtest_filter=Golden.*)
set_tests_properties(test_golden_direct PROPERTIES ENVIRONMENT HANDS_CONV=direct TIMEOUT 600)

# The ResNet-18 policy (issue 16): its kernels and layers, and the golden PyTorch step.
hands_test(test_resnet SOURCES test_resnet_kernels.cpp test_resnet_net.cpp LIBS hands::learn)
add_test(NAME test_resnet_reference_path COMMAND test_resnet)
# The whole ResNet suite on the scalar kernels: seconds at -O3, ~15 minutes at the debug preset's
# -O0 with sanitizers on a shared 2-core machine.
if(HANDS_SANITIZE)
  set(resnet_reference_timeout 2400)
else()
  set(resnet_reference_timeout 600)
endif()
set_tests_properties(test_resnet_reference_path PROPERTIES ENVIRONMENT HANDS_KERNELS=reference
  TIMEOUT ${resnet_reference_timeout})

# DAC (issue 17): the demonstrations file, finite differences of the discriminator (with its
# gradient penalty), actor and critic objectives, absorbing states, determinism; the golden
# discriminator step against tools/golden/dac_update.py (tests/data/golden/dac-disc) and one whole
# update against tools/golden/dac_full_update.py (tests/data/golden/dac-h+3; the interchange of
# tools/interchange.hpp, hence hands_tools_lib).
hands_test(test_dac SOURCES test_dac.cpp LIBS hands_tools_lib)
