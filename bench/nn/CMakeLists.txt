# nn_bench: engine benchmarks (the CLI's `denoise bench nn` runs the same library function).
add_executable(nn_bench nn_bench.cpp)
target_link_libraries(nn_bench PRIVATE dn_nn)
target_compile_options(nn_bench PRIVATE -O3 -DNDEBUG)

# bf16_gemm: Eigen fp32 against oneDNN fp32 and bf16 matmuls on the paper update's products (issue 22,
# item 3). Built only where Debian's libdnnl-dev is installed; the product does not use oneDNN.
find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp)
find_library(DNNL_LIBRARY dnnl)
if(DNNL_INCLUDE_DIR AND DNNL_LIBRARY)
  add_executable(bf16_gemm bf16_gemm.cpp)
  target_include_directories(bf16_gemm PRIVATE ${DNNL_INCLUDE_DIR})
  target_link_libraries(bf16_gemm PRIVATE dn_nn ${DNNL_LIBRARY})
  target_compile_options(bf16_gemm PRIVATE -O3 -DNDEBUG)
endif()
