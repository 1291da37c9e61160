# lib/nn: float32 tensors, reverse-mode autodiff, layers, Adam and safetensors on Eigen (internal API).
find_package(OpenMP REQUIRED COMPONENTS CXX)

add_library(dn_nn STATIC
  adam.cpp
  arena.cpp
  bench.cpp
  distributions.cpp
  flops.cpp
  modules.cpp
  ops_conv.cpp
  ops_dense.cpp
  ops_elementwise.cpp
  ops_gru.cpp
  ops_norm.cpp
  ops_shape.cpp
  safetensors.cpp
  tape.cpp
  tensor.cpp
  threads.cpp)
target_compile_features(dn_nn PUBLIC cxx_std_20)
target_link_libraries(dn_nn PUBLIC dn_core Eigen3::Eigen OpenMP::OpenMP_CXX)
# The GEMM and im2col loops dominate training time; keep them optimised even in Debug builds of the rest.
target_compile_options(dn_nn PRIVATE -O3)
