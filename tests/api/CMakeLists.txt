# The C API as a C99 program sees it: strict flags, public headers only, linked to libdenoise.so.
add_executable(c_api_test c_api_test.c)
target_link_libraries(c_api_test PRIVATE denoise)
set_target_properties(c_api_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_api_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_api_test COMMAND c_api_test)

# The same headers compile as C++ too.
add_executable(cxx_header_test cxx_header_test.cpp)
target_link_libraries(cxx_header_test PRIVATE denoise)
target_compile_options(cxx_header_test PRIVATE -Wall -Wextra -pedantic -Werror)
add_test(NAME cxx_header_test COMMAND cxx_header_test)

# The trainer and agent API from C99, with an agent shared by two threads.
find_package(Threads REQUIRED)
add_executable(c_trainer_test c_trainer_test.c)
target_link_libraries(c_trainer_test PRIVATE denoise Threads::Threads m)
set_target_properties(c_trainer_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_trainer_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_trainer_test COMMAND c_trainer_test)

# An agent that acts on stacked frames (model.kind = curl) through the C API.
add_executable(c_frame_agent_test c_frame_agent_test.c)
target_link_libraries(c_frame_agent_test PRIVATE denoise)
set_target_properties(c_frame_agent_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_frame_agent_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_frame_agent_test COMMAND c_frame_agent_test)

# The struct_size promise: every release size of every struct, the pre-0.7 _init symbols, larger structs.
add_executable(c_struct_sizes_test c_struct_sizes_test.c)
target_link_libraries(c_struct_sizes_test PRIVATE denoise)
set_target_properties(c_struct_sizes_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_struct_sizes_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_struct_sizes_test COMMAND c_struct_sizes_test)

# Bad input through every exported call (issue 25, item 5), on the example run's agent.
add_executable(c_bad_input_test c_bad_input_test.c)
target_link_libraries(c_bad_input_test PRIVATE denoise m)
set_target_properties(c_bad_input_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_bad_input_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_bad_input_test COMMAND c_bad_input_test ${PROJECT_BINARY_DIR}/examples/example_debug_run)
set_tests_properties(c_bad_input_test PROPERTIES FIXTURES_REQUIRED example_run)
