cmake_minimum_required(VERSION 3.20)
project(denoise VERSION 0.9.1 LANGUAGES C CXX
        DESCRIPTION "Denoised MDPs: world models that separate signal from noise, with a C ABI")

include(GNUInstallDirs)

# Fast rebuilds: use ccache when it is installed.
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
# Everything is linked into libdenoise.so, so static parts are position independent and hidden.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_C_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib/static)

option(DENOISE_BUILD_TESTS "Build the tests" ON)
option(DENOISE_BUILD_BENCH "Build the benchmark and fidelity programs in bench/" ON)
option(DENOISE_NATIVE "Tune for the build machine (-march=native)" ON)
# Set by the asan and tsan presets (CMakePresets.json): tests that load the library into another
# runtime (Python) preload the sanitizer's runtime, or are left out where it cannot work.
set(DENOISE_SANITIZER "" CACHE STRING "Sanitizer the build is instrumented with: asan, tsan or empty")

if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  add_compile_options(-Wall -Wextra)
  if(DENOISE_NATIVE)
    add_compile_options(-march=native)
    # GCC 12's own avx512fintrin.h trips -Wmaybe-uninitialized (its "__Y = __Y" idiom)
    # at every Eigen kernel: hundreds of warnings in GCC's header, none in ours (measured with GCC 12 only).
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
      add_compile_options(-Wno-maybe-uninitialized)
    endif()
  endif()
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(ODE REQUIRED IMPORTED_TARGET ode)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)

# Public headers (C99) and the generated version header.
configure_file(include/denoise/version.h.in ${PROJECT_BINARY_DIR}/include/denoise/version.h @ONLY)
add_library(denoise_headers INTERFACE)
target_include_directories(denoise_headers INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:include>)

add_subdirectory(lib)
add_subdirectory(envs)
add_subdirectory(bindings_c)
add_subdirectory(cli)

# The PyTorch references of `denoise bench ... --torch`: copied next to the build's bin/ as they are
# installed (share/denoise/torch), so the CLI finds them from a build tree and from an install alike.
set(DENOISE_TORCH_SCRIPTS bench/torch/denoise_torch.py bench/torch/sac_torch.py bench/torch/tia_torch.py bench/torch/pixel_torch.py bench/nn/encdec_torch.py bench/nn/gru_mlp.py)
foreach(script IN LISTS DENOISE_TORCH_SCRIPTS)
  get_filename_component(script_name ${script} NAME)
  configure_file(${script} ${PROJECT_BINARY_DIR}/share/denoise/torch/${script_name} COPYONLY)
endforeach()
install(PROGRAMS ${DENOISE_TORCH_SCRIPTS} DESTINATION ${CMAKE_INSTALL_DATADIR}/denoise/torch)
if(DENOISE_BUILD_BENCH)
  add_subdirectory(bench/nn)
  add_subdirectory(bench/envs)
  add_subdirectory(bench/train)
endif()

if(DENOISE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(examples)
endif()

# Installation: headers, libdenoise.so, the CLI, a CMake package (denoise::denoise) and denoise.pc.
include(CMakePackageConfigHelpers)
install(DIRECTORY include/denoise DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.h")
install(FILES ${PROJECT_BINARY_DIR}/include/denoise/version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/denoise)
install(TARGETS denoise denoise_headers EXPORT denoiseTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS denoise_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(EXPORT denoiseTargets NAMESPACE denoise:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/denoise)
configure_package_config_file(cmake/denoiseConfig.cmake.in ${PROJECT_BINARY_DIR}/denoiseConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/denoise)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/denoiseConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/denoiseConfig.cmake ${PROJECT_BINARY_DIR}/denoiseConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/denoise)
configure_file(cmake/denoise.pc.in ${PROJECT_BINARY_DIR}/denoise.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/denoise.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
