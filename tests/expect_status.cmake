# Runs COMMAND with ARGS (a list) and fails unless it exits with EXPECT_STATUS; prints the
# status and the command's output, so PASS_REGULAR_EXPRESSION can check the message as well.
# A crash (a signal) is never an expected status.
execute_process(COMMAND ${COMMAND} ${ARGS} RESULT_VARIABLE status OUTPUT_VARIABLE out
                ERROR_VARIABLE err)
if(NOT status STREQUAL "${EXPECT_STATUS}")
  message(FATAL_ERROR "exit status '${status}', expected ${EXPECT_STATUS}\n${out}${err}")
endif()
message("exit status ${status} as expected\n${out}${err}")
