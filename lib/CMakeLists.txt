# lib/core: error type and seeded RNG shared by every component (header-only).
add_library(dn_core INTERFACE)
target_include_directories(dn_core INTERFACE ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dn_core INTERFACE denoise_headers)

# lib/nn: tensors, autodiff, layers, Adam, safetensors on Eigen.
add_subdirectory(nn)

# lib/train: configuration, replay, the trainer loop and checkpoints.
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
add_library(dn_train STATIC train/config.cpp train/replay.cpp)
target_link_libraries(dn_train PUBLIC dn_core PRIVATE PkgConfig::TOMLPP)
