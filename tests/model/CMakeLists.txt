dn_add_test(model_test SOURCES world_model_test.cpp LIBS dn_model)
dn_add_test(tia_test SOURCES tia_test.cpp LIBS dn_model)
