hands_test(test_render SOURCES test_render.cpp LIBS hands::render)
hands_test(test_lod SOURCES test_lod.cpp LIBS hands::render hands::envs)
