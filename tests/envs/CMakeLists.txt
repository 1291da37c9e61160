dn_add_test(envs_test SOURCES rewards_test.cpp reacher_test.cpp LIBS dn_envs)
