# tests/nn: gradient checks of every op and module, Adam, safetensors, determinism.
dn_add_test(nn_tests
  SOURCES
    ${CMAKE_CURRENT_SOURCE_DIR}/test_tape.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/test_ops.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/test_conv.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/test_gru_distributions.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/test_modules_adam.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/test_safetensors.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/test_signal_hold.cpp
  LIBS dn_nn)
