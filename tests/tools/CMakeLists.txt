hands_test(test_cli SOURCES test_cli.cpp LIBS hands::core)
target_compile_definitions(test_cli PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_cli hands)
hands_test(test_report SOURCES test_report.cpp LIBS hands::core PNG::PNG)
target_compile_definitions(test_report PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_report hands)

# What the agent sees: the views of the real scene, checked on pixels.
hands_test(test_views SOURCES test_views.cpp LIBS hands::envs hands::render)
hands_test(test_cube_views SOURCES test_cube_views.cpp LIBS hands::envs hands::render)

hands_test(test_train SOURCES test_train.cpp LIBS hands_tools_lib)

# The learning test (minutes, not seconds): 3+p learns reduced reach-hard from pixels, p cannot.
# Each case runs alone (RUN_SERIAL: both cores for one training run) with a 10-minute limit.
add_executable(test_learning test_learning.cpp)
target_link_libraries(test_learning PRIVATE hands_tools_lib hands::core GTest::gtest_main hands_options)
gtest_discover_tests(test_learning DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE LABELS learning)

# Sweeps: expansion, refusals, the local backend on tiny runs (it starts the hands binary).
hands_test(test_sweep SOURCES test_sweep.cpp LIBS hands_tools_lib)
target_compile_definitions(test_sweep PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_sweep hands)

# A real one-node Slurm (munge, slurmctld, slurmd from slurm-wlm) running sweeps/tiny.toml as a
# job array with a simulated preemption. Needs root; exit 77 = skipped.
add_test(NAME slurm_sweep_preemption
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm.sh $<TARGET_FILE:hands>
                 ${PROJECT_SOURCE_DIR}/sweeps/tiny.toml)
set_tests_properties(slurm_sweep_preemption PROPERTIES LABELS slurm TIMEOUT 300 SKIP_RETURN_CODE 77
                     RUN_SERIAL TRUE)

# The performance gate (label perf): U test and verdict on fixed samples, `hands perf compare` on
# fixed files, and a tiny interleaved A/A and planted-slowdown run of `hands perf run`.
add_executable(test_perf test_perf.cpp)
target_link_libraries(test_perf PRIVATE hands_tools_lib hands::core GTest::gtest_main hands_options)
target_compile_definitions(test_perf PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_perf hands)
gtest_discover_tests(test_perf DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS perf)

# learner=dagger end to end at a tiny size: logs, exact resume, threads, refusals, the dataset file.
hands_test(test_dagger SOURCES test_dagger.cpp LIBS hands_tools_lib)
target_compile_definitions(test_dagger PRIVATE HANDS_BINARY="$<TARGET_FILE:hands>")
add_dependencies(test_dagger hands)
# learner=dac end to end (issue 17): `hands demos`, exact resume, 1 vs 2 threads, refusals.
hands_test(test_dac_train SOURCES test_dac_train.cpp LIBS hands_tools_lib)
# kill -9 at an arbitrary instant after the replay ring wrapped, then resume (issue 24): every
# learner with a replay and a sweep, byte for byte against runs never interrupted (~1-2 minutes).
# The debug preset's -O0 + sanitizers makes each case ~30x slower: 30 minutes there.
add_executable(test_kill test_kill.cpp)
target_link_libraries(test_kill PRIVATE hands::core GTest::gtest_main hands_options)
target_compile_definitions(test_kill PRIVATE HANDS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             HANDS_BINARY="$<TARGET_FILE:hands>")
if(HANDS_SANITIZE)
  set(kill_timeout 1800)
else()
  set(kill_timeout 600)
endif()
gtest_discover_tests(test_kill DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${kill_timeout})
add_dependencies(test_kill hands)
