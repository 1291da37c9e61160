dn_add_test(envs_test SOURCES rewards_test.cpp reacher_test.cpp distractors_test.cpp cheetah_test.cpp walker_test.cpp conformance_test.cpp LIBS dn_envs opencv_core opencv_videoio)
