# Data-parallel training over MPI: 2-process tests under mpirun (as root in CI: --allow-run-as-root,
# --oversubscribe; this machine's loopback and shared memory only). Built where lib/dist has MPI.
if(NOT DENOISE_HAVE_MPI)
  message(STATUS "denoise: no MPI, the 2-process tests are not built")
  return()
endif()
find_program(DENOISE_MPIEXEC NAMES mpiexec mpirun)
if(NOT DENOISE_MPIEXEC)
  message(STATUS "denoise: no mpiexec, the 2-process tests are not built")
  return()
endif()
set(DENOISE_MPI_ENV
  OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
  OMPI_MCA_btl=self,vader,tcp OMPI_MCA_btl_tcp_if_include=lo OMPI_MCA_oob_tcp_if_include=lo
  OMPI_MCA_rmaps_base_oversubscribe=1)
set(DENOISE_MPIRUN ${DENOISE_MPIEXEC} --oversubscribe -np 2)

# dn_mpi_test(NAME SOURCE): a doctest executable like dn_add_test's, registered as a 2-process run.
function(dn_mpi_test name source)
  add_executable(${name} ${PROJECT_SOURCE_DIR}/tests/doctest_main.cpp ${source})
  target_include_directories(${name} PRIVATE ${DOCTEST_INCLUDE_DIR} ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE dn_train)
  target_compile_options(${name} PRIVATE -O2)
  add_test(NAME ${name} COMMAND ${DENOISE_MPIRUN} $<TARGET_FILE:${name}>)
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${DENOISE_MPI_ENV}" TIMEOUT 600 PROCESSORS 2)
endfunction()

dn_mpi_test(dist_update_test update_equal_test.cpp)
dn_mpi_test(dist_trainer_test trainer_test.cpp)

# `mpirun -np 2 denoise train`: a rank killed mid-run ends the job in bounded time, the checkpoint loads.
add_test(NAME dist_kill_rank COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/kill_rank_test.sh $<TARGET_FILE:denoise_cli> ${DENOISE_MPIEXEC}
                                     ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(dist_kill_rank PROPERTIES ENVIRONMENT "${DENOISE_MPI_ENV}" TIMEOUT 300 PROCESSORS 2)
