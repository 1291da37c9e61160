# Reliability (issue 25): a training run SIGKILLed 24 times and resumed equals an uninterrupted one.
add_test(NAME kill_resume_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/kill_resume_test.sh $<TARGET_FILE:denoise_cli>)
