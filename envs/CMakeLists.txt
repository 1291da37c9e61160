# envs/: physics (ODE), offscreen rendering (OSMesa), tasks, distractors and the env registry.
# It knows nothing of learning; it depends on lib/core, ODE, OSMesa, OpenCV and Eigen (small linear solves) only.

add_subdirectory(render)

add_library(dn_envs STATIC
  physics/ode_world.cpp
  distractors/video_source.cpp
  distractors/video_background.cpp
  distractors/camera_jitter.cpp
  reacher/reacher.cpp
  physics/planar.cpp
  cheetah/cheetah.cpp
  walker/walker.cpp
  desk/desk_arm.cpp
  desk/desk_task.cpp
  desk/desk_noise.cpp
  desk/desk_image.cpp
  rewards.cpp
  environment.cpp
  registry.cpp)
target_include_directories(dn_envs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dn_envs PUBLIC dn_core dn_render PRIVATE Eigen3::Eigen PkgConfig::ODE opencv_core opencv_imgproc opencv_videoio)
