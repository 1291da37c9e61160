# libdenoise.so: the only place with extern "C" definitions. Everything else is linked in statically
# and hidden; only DN_API symbols are exported.
add_library(denoise SHARED status.cpp struct_abi.cpp legacy_init.cpp env.cpp trainer.cpp agent.cpp bench.cpp)
target_include_directories(denoise PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(denoise PRIVATE DN_BUILDING_LIBRARY)
# Debug info for the exported layer (the C structs and signatures) in every build type: the ABI check
# (tests/abi/abi_check.sh, abidiff) reads the public types from it. No code changes; a few hundred KB.
# Paths in it are relative to the checkout, so every clone's library describes itself the same way.
target_compile_options(denoise PRIVATE -g -fdebug-prefix-map=${PROJECT_SOURCE_DIR}=. -fdebug-prefix-map=${PROJECT_BINARY_DIR}=build)
target_link_libraries(denoise PUBLIC denoise_headers PRIVATE dn_envs dn_train dn_bench)
target_link_options(denoise PRIVATE -Wl,--exclude-libs,ALL -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
# Every symbol resolved at link time, except in clang sanitizer builds: clang leaves the sanitizer's
# runtime out of shared libraries (the executable brings it).
if(NOT (DENOISE_SANITIZER AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang"))
  target_link_options(denoise PRIVATE -Wl,--no-undefined)
endif()
set_property(TARGET denoise APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
set_target_properties(denoise PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  OUTPUT_NAME denoise)
target_sources(denoise PRIVATE analysis.cpp)
target_link_libraries(denoise PRIVATE dn_analysis)
target_sources(denoise PRIVATE regress.cpp)
target_link_libraries(denoise PRIVATE dn_regress)
