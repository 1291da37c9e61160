dn_add_test(train_test SOURCES config_test.cpp replay_test.cpp trainer_test.cpp checkpoint_test.cpp LIBS dn_train)
