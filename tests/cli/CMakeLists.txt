# The CLI as a user runs it, on the run that examples/ trains (the example_run fixture).
add_test(NAME cli_eval_threads
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_threads_test.sh $<TARGET_FILE:denoise_cli>
                 ${PROJECT_BINARY_DIR}/examples/example_debug_run)
set_tests_properties(cli_eval_threads PROPERTIES FIXTURES_REQUIRED example_run)

# Our world-model and policy updates against the PyTorch reference on the same case (skips without torch).
add_test(NAME cli_torch_reference COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/torch_reference_test.sh $<TARGET_FILE:denoise_cli>)
set_tests_properties(cli_torch_reference PROPERTIES SKIP_RETURN_CODE 77)

# The comparison-grid driver (bench/paper/sweep.py) on a tiny debug grid (skips without GNU parallel).
add_test(NAME cli_paper_sweep
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/sweep_test.sh $<TARGET_FILE:denoise_cli> ${PROJECT_SOURCE_DIR})
set_tests_properties(cli_paper_sweep PROPERTIES SKIP_RETURN_CODE 77)

# The model-free pixel baselines (CURL, DBC, PI-SAC) through the CLI: train, resume, eval, probe (debug sizes).
add_test(NAME cli_pixel_baselines COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/baselines_test.sh $<TARGET_FILE:denoise_cli>
                                          ${CMAKE_CURRENT_BINARY_DIR} ${PROJECT_SOURCE_DIR})

# The contrastive encoder through the CLI: pretrain, regress --encoder on it, refusals (debug sizes).
add_test(NAME cli_pretrain COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/pretrain_test.sh $<TARGET_FILE:denoise_cli>
                                   ${CMAKE_CURRENT_BINARY_DIR})
