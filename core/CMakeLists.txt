add_library(hands_core args.cpp checkpoint.cpp csv.cpp files.cpp plot.cpp npy.cpp stats.cpp progress.cpp threads.cpp)
add_library(hands::core ALIAS hands_core)
target_include_directories(hands_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(hands_core PUBLIC TBB::tbb Threads::Threads PRIVATE PNG::PNG PkgConfig::PLPLOT hands_options)
