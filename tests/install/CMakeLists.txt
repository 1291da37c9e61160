add_test(NAME exported_symbols COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/exported_symbols_test.sh $<TARGET_FILE:denoise>)
add_test(NAME install_consumer COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
if(DENOISE_SANITIZER STREQUAL "asan")
  set_tests_properties(install_consumer PROPERTIES ENVIRONMENT
                       "CFLAGS=-fsanitize=address,undefined;LDFLAGS=-fsanitize=address,undefined")
elseif(DENOISE_SANITIZER STREQUAL "tsan")
  set_tests_properties(install_consumer PROPERTIES ENVIRONMENT "CFLAGS=-fsanitize=thread;LDFLAGS=-fsanitize=thread")
endif()
