dn_add_test(render_test SOURCES render_test.cpp LIBS dn_render)
