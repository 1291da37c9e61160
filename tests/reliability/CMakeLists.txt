# Reliability (issue 25): a training run SIGKILLed 24 times and resumed equals an uninterrupted one.
add_test(NAME kill_resume_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/kill_resume_test.sh $<TARGET_FILE:denoise_cli>)

# Disk faults: a full disk and a read-only run directory stop with the file named, keep a loadable
# checkpoint and resume (root and tmpfs; skips otherwise).
add_test(NAME disk_fault_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/disk_fault_test.sh $<TARGET_FILE:denoise_cli>)
set_tests_properties(disk_fault_test PROPERTIES SKIP_RETURN_CODE 77)

# A training stopped by a storm of SIGTERMs stops cleanly: no signal handler runs inside oneDNN's kernels
# (lib/nn/signal_hold.h).
add_test(NAME signal_stop_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/signal_stop_test.sh $<TARGET_FILE:denoise_cli>)
