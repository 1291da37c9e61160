# The `denoise` command-line tool: CLI11 over the public C API (plus OpenCV to write videos).
add_executable(denoise_cli main.cpp common.cpp video.cpp envs_command.cpp rollout_command.cpp bench_command.cpp
  train_command.cpp eval_command.cpp visualize_command.cpp plot_command.cpp probe_command.cpp regress_command.cpp pretrain_command.cpp panels.cpp)
target_include_directories(denoise_cli PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(denoise_cli PRIVATE denoise CLI11::CLI11 Threads::Threads opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio)
set_target_properties(denoise_cli PROPERTIES OUTPUT_NAME denoise
  BUILD_RPATH "$ORIGIN/../lib" INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
