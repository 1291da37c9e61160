# Example programs that CI builds and runs (see README).
add_executable(example_rollout c/rollout.c)
target_link_libraries(example_rollout PRIVATE denoise)
target_compile_options(example_rollout PRIVATE -Wall -Wextra -pedantic -Werror)
set_target_properties(example_rollout PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
add_test(NAME example_c_rollout COMMAND example_rollout reacher_easy 7)

find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME example_python_env
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python/denoise_env.py --lib $<TARGET_FILE:denoise>)
endif()
