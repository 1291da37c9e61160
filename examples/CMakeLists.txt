# Example programs that CI builds and runs (see README).
add_executable(example_rollout c/rollout.c)
target_link_libraries(example_rollout PRIVATE denoise)
target_compile_options(example_rollout PRIVATE -Wall -Wextra -pedantic -Werror)
set_target_properties(example_rollout PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
add_test(NAME example_c_rollout COMMAND example_rollout reacher_easy 7)

find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND AND NOT DENOISE_SANITIZER STREQUAL "tsan")
  add_test(NAME example_python_env
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python/denoise_env.py --lib $<TARGET_FILE:denoise>)
  if(DENOISE_SANITIZER STREQUAL "asan")
    # An instrumented library inside an uninstrumented interpreter needs ASan's runtime loaded first;
    # the interpreter's own allocations at exit are not ours to leak-check.
    # libstdc++ too, so that ASan's __cxa_throw interceptor finds the real one when it starts.
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so OUTPUT_VARIABLE asan_runtime
                    OUTPUT_STRIP_TRAILING_WHITESPACE)
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libstdc++.so OUTPUT_VARIABLE cxx_runtime
                    OUTPUT_STRIP_TRAILING_WHITESPACE)
    set_tests_properties(example_python_env PROPERTIES ENVIRONMENT
                         "LD_PRELOAD=${asan_runtime}:${cxx_runtime};ASAN_OPTIONS=abort_on_error=1:detect_leaks=0")
  endif()
endif()

# Load a trained agent and act: the run is made first by a short debug-preset training (a CTest fixture).
add_executable(example_act c/act.c)
target_link_libraries(example_act PRIVATE denoise)
target_compile_options(example_act PRIVATE -Wall -Wextra -pedantic -Werror)
set_target_properties(example_act PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
set(example_run ${CMAKE_CURRENT_BINARY_DIR}/example_debug_run)
add_test(NAME example_train_debug_run
         COMMAND ${CMAKE_COMMAND} -E env --unset=TERM
                 $<TARGET_FILE:denoise_cli> train --env reacher_easy --preset debug --steps 2000 --out ${example_run} --threads 1)
set_tests_properties(example_train_debug_run PROPERTIES FIXTURES_SETUP example_run)
add_test(NAME example_clean_debug_run COMMAND ${CMAKE_COMMAND} -E rm -rf ${example_run})
set_tests_properties(example_clean_debug_run PROPERTIES FIXTURES_SETUP example_run_clean)
set_tests_properties(example_train_debug_run PROPERTIES FIXTURES_REQUIRED example_run_clean)
add_test(NAME example_c_act COMMAND example_act ${example_run} 2 5)
set_tests_properties(example_c_act PROPERTIES FIXTURES_REQUIRED example_run)
