hands_test(test_envs SOURCES test_batch.cpp test_tasks.cpp test_task_specifics.cpp LIBS hands::envs)
