hands_test(test_envs SOURCES test_batch.cpp test_tasks.cpp LIBS hands::envs)
