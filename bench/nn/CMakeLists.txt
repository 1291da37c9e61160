# nn_bench: engine benchmarks (the CLI's `denoise bench nn` runs the same library function).
add_executable(nn_bench nn_bench.cpp)
target_link_libraries(nn_bench PRIVATE dn_nn)
target_compile_options(nn_bench PRIVATE -O3 -DNDEBUG)
