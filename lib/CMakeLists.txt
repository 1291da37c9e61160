# Dependencies between the folders of lib/ point one way (a folder includes headers only of the folders
# to its left; envs/ sits beside lib/ and is used from train on):
#   core <- nn <- dist (data-parallel processes: the communicator, gradient averaging; MPI inside only)
#   core <- nn <- model <- agent    <- train <- regress (the joint-position regression: runs and envs; its contrastive encoder)
#                       <- analysis <-       <- bench   (`denoise bench train`, /proc reads)
#   analysis: encode, region_error, plot, probe (core, nn, model only); train uses plot, region_error, encode.
# Targets: dn_core, dn_nn, dn_model (lib/model and lib/agent), dn_analysis, dn_train, dn_regress, dn_bench.

# lib/core: error type and seeded RNG shared by every component (header-only).
add_library(dn_core INTERFACE)
target_include_directories(dn_core INTERFACE ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dn_core INTERFACE denoise_headers)

# lib/nn: tensors, autodiff, layers, Adam, safetensors on Eigen.
add_subdirectory(nn)

# lib/model and lib/agent: the world-model families (Denoised MDP / Dreamer, TIA) and the policy learners on lib/nn.
add_library(dn_model STATIC
  model/rssm.cpp model/conv_nets.cpp model/world_model.cpp model/family.cpp model/rssm_family.cpp
  model/tia.cpp model/tia_family.cpp
  agent/actor_critic.cpp agent/acting.cpp agent/policy_learner.cpp agent/sac.cpp agent/latent_sac.cpp agent/frame_stack.cpp agent/pixel_sac.cpp agent/curl.cpp agent/dbc.cpp agent/pisac.cpp)
target_link_libraries(dn_model PUBLIC dn_nn)

# lib/dist: the trainer's peers. MPI (Open MPI, scripts/install-deps.sh installs it) where it is found;
# without it (or with DENOISE_MPI=OFF) one process only. No public header includes mpi.h.
option(DENOISE_MPI "Data-parallel training over MPI when an MPI library is found" ON)
add_library(dn_dist STATIC dist/communicator.cpp)
target_link_libraries(dn_dist PUBLIC dn_nn)
if(DENOISE_MPI)
  find_package(MPI COMPONENTS C QUIET)
endif()
if(DENOISE_MPI AND MPI_C_FOUND)
  target_sources(dn_dist PRIVATE dist/mpi_communicator.cpp)
  target_link_libraries(dn_dist PRIVATE MPI::MPI_C)
  # OMPI_SKIP_MPICXX: the C API only (mpi.h would pull in the removed C++ bindings otherwise).
  target_compile_definitions(dn_dist PRIVATE DENOISE_HAVE_MPI OMPI_SKIP_MPICXX MPICH_SKIP_MPICXX)
  message(STATUS "denoise: data-parallel training over MPI (${MPI_C_LIBRARIES})")
  set(DENOISE_HAVE_MPI ON CACHE INTERNAL "")
else()
  message(STATUS "denoise: no MPI (one process per run)")
  set(DENOISE_HAVE_MPI OFF CACHE INTERNAL "")
endif()

# lib/train: configuration, replay, the trainer loop, checkpoints and loaded agents.
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
find_package(nlohmann_json 3 REQUIRED)
add_library(dn_train STATIC
  train/augment.cpp train/config.cpp train/replay.cpp train/trainer.cpp train/checkpoint.cpp train/networks.cpp train/episode_runner.cpp train/loaded_agent.cpp train/region_eval.cpp)
target_include_directories(dn_train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dn_train PUBLIC dn_core dn_model dn_envs dn_dist PRIVATE PkgConfig::TOMLPP nlohmann_json::nlohmann_json)

# lib/analysis: posterior encoding and decoding of chosen latents, ridge probes, learning-curve plots.
add_library(dn_analysis STATIC analysis/encode.cpp analysis/probe.cpp analysis/plot.cpp analysis/region_error.cpp)
target_include_directories(dn_analysis PUBLIC ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(dn_analysis PUBLIC dn_core dn_model PRIVATE nlohmann_json::nlohmann_json opencv_core opencv_imgproc opencv_imgcodecs)
target_link_libraries(dn_train PRIVATE dn_analysis)

# lib/regress: the joint-position regression experiment (needs runs and envs, so above dn_train).
add_library(dn_regress STATIC regress/regress.cpp regress/encoder_run.cpp regress/contrastive_augment.cpp regress/align_uniform.cpp)
target_link_libraries(dn_regress PUBLIC dn_analysis dn_train dn_envs PRIVATE nlohmann_json::nlohmann_json opencv_core opencv_imgproc)

# lib/bench: the training benchmarks of `denoise bench train` and the PyTorch reference's case files.
add_library(dn_bench STATIC bench/train_bench.cpp)
target_link_libraries(dn_bench PUBLIC dn_train dn_nn)
