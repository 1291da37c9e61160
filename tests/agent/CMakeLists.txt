dn_add_test(agent_test SOURCES sac_test.cpp latent_sac_test.cpp LIBS dn_model)
