# ABI stability: a C program compiled against the 0.2.0 headers, run against this library.
add_executable(c_old_caller_test old_caller_0_2.c)
target_include_directories(c_old_caller_test BEFORE PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include-0.2.0)
target_link_libraries(c_old_caller_test PRIVATE denoise)
set_target_properties(c_old_caller_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_old_caller_test PRIVATE -Wall -Wextra -Werror -O2)
add_test(NAME c_old_caller_test COMMAND sh -c "rm -rf old_caller_run && exec $<TARGET_FILE:c_old_caller_test> old_caller_run")
set_tests_properties(c_old_caller_test PROPERTIES WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# The ABI against the committed baseline dump (abidiff; skips without abigail-tools).
add_test(NAME abi_check COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/abi_check.sh $<TARGET_FILE:denoise>)
set_tests_properties(abi_check PROPERTIES SKIP_RETURN_CODE 77)
