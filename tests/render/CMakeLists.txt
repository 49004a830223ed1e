hands_test(test_render SOURCES test_render.cpp LIBS hands::render)
