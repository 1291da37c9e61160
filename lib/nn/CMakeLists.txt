# lib/nn: float32 tensors, reverse-mode autodiff, layers, Adam and safetensors on Eigen (internal API).
find_package(OpenMP REQUIRED COMPONENTS CXX)

add_library(dn_nn STATIC
  adam.cpp
  arena.cpp
  bench.cpp
  distributions.cpp
  flops.cpp
  gemm.cpp
  modules.cpp
  ops_conv.cpp
  ops_dense.cpp
  ops_elementwise.cpp
  ops_gru.cpp
  ops_norm.cpp
  ops_shape.cpp
  safetensors.cpp
  sgd.cpp
  signal_hold.cpp
  tape.cpp
  tensor.cpp
  threads.cpp)
target_compile_features(dn_nn PUBLIC cxx_std_20)
target_link_libraries(dn_nn PUBLIC dn_core Eigen3::Eigen OpenMP::OpenMP_CXX)
# The GEMM and im2col loops dominate training time; keep them optimised even in Debug builds of the rest.
target_compile_options(dn_nn PRIVATE -O3)
# oneDNN's sgemm for the matrix products where Debian's libdnnl-dev is installed (scripts/install-deps.sh
# installs it); without it, Eigen's. DENOISE_ONEDNN=OFF forces Eigen.
option(DENOISE_ONEDNN "Matrix products through oneDNN when it is found" ON)
find_path(DENOISE_DNNL_INCLUDE oneapi/dnnl/dnnl.h)
find_library(DENOISE_DNNL_LIBRARY dnnl)
if(DENOISE_ONEDNN AND DENOISE_DNNL_INCLUDE AND DENOISE_DNNL_LIBRARY)
  target_include_directories(dn_nn PRIVATE ${DENOISE_DNNL_INCLUDE})
  target_link_libraries(dn_nn PRIVATE ${DENOISE_DNNL_LIBRARY})
  target_compile_definitions(dn_nn PRIVATE DENOISE_HAVE_ONEDNN)
  message(STATUS "denoise: matrix products through oneDNN (${DENOISE_DNNL_LIBRARY})")
else()
  message(STATUS "denoise: matrix products through Eigen")
endif()
