# libdenoise.so: the only place with extern "C" definitions. Everything else is linked in statically
# and hidden; only DN_API symbols are exported.
add_library(denoise SHARED status.cpp env.cpp trainer.cpp agent.cpp bench.cpp)
target_include_directories(denoise PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(denoise PRIVATE DN_BUILDING_LIBRARY)
target_link_libraries(denoise PUBLIC denoise_headers PRIVATE dn_envs dn_train dn_bench)
target_link_options(denoise PRIVATE -Wl,--exclude-libs,ALL -Wl,--no-undefined
                    -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
set_property(TARGET denoise APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
set_target_properties(denoise PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  OUTPUT_NAME denoise)
target_sources(denoise PRIVATE analysis.cpp)
target_link_libraries(denoise PRIVATE dn_analysis)
target_sources(denoise PRIVATE regress.cpp)
target_link_libraries(denoise PRIVATE dn_regress)
