hands_test(test_core SOURCES test_rng.cpp test_args.cpp test_files.cpp LIBS hands::core)
