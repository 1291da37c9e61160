# lib/analysis (probes, plots) and the visualize command's panel layout.
dn_add_test(analysis_test SOURCES probe_test.cpp plot_test.cpp panels_test.cpp regress_test.cpp region_error_test.cpp align_uniform_test.cpp ${PROJECT_SOURCE_DIR}/cli/panels.cpp
            LIBS dn_analysis dn_regress opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(analysis_test PRIVATE ${PROJECT_SOURCE_DIR})

# dn_agent_encode_sequence / dn_agent_decode / dn_probe_ridge / dn_plot_runs from C99 on a debug-preset run.
add_executable(c_analysis_test c_analysis_test.c)
target_link_libraries(c_analysis_test PRIVATE denoise m)
set_target_properties(c_analysis_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_analysis_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_analysis_test COMMAND c_analysis_test)

# dn_regress_run / dn_regress_curve_points / dn_plot_curves from C99 (a scratch encoder on reacher_easy).
add_executable(c_regress_test c_regress_test.c)
target_link_libraries(c_regress_test PRIVATE denoise m)
set_target_properties(c_regress_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_regress_test PRIVATE -Wall -Wextra -pedantic -Werror -O2)
add_test(NAME c_regress_test COMMAND c_regress_test)
