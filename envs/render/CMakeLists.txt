# envs/render: OSMesa offscreen OpenGL renderer of a Scene.
add_library(dn_render STATIC renderer.cpp)
target_include_directories(dn_render PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dn_render PUBLIC dn_core PRIVATE PkgConfig::OSMESA)
