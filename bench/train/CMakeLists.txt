# model_fit: a world model trained alone on a run's replay, to check that it can predict the reward.
add_executable(model_fit model_fit.cpp)
target_link_libraries(model_fit PRIVATE dn_train dn_analysis opencv_core opencv_imgproc opencv_imgcodecs)
target_compile_options(model_fit PRIVATE -O3 -DNDEBUG)

# region_fit: the video-background failure in miniature (synthetic episodes, per-region error).
add_executable(region_fit region_fit.cpp)
target_link_libraries(region_fit PRIVATE dn_analysis dn_model)
target_compile_options(region_fit PRIVATE -O3 -DNDEBUG)
