hands_test(test_core SOURCES test_rng.cpp test_args.cpp test_files.cpp test_plot.cpp test_stats.cpp test_threads.cpp test_progress.cpp LIBS hands::core PNG::PNG)
