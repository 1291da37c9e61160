dn_add_test(agent_test SOURCES sac_test.cpp latent_sac_test.cpp curl_test.cpp dbc_test.cpp pisac_test.cpp LIBS dn_model)
target_include_directories(agent_test PRIVATE ${PROJECT_SOURCE_DIR}/tests)
