hands_test(test_envs SOURCES test_batch.cpp test_tasks.cpp test_task_specifics.cpp test_arm.cpp test_peg.cpp
           test_objects.cpp test_cube.cpp LIBS hands::envs)
