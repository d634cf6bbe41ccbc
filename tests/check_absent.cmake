# Fails when FILE exists (a file a run must not have created).
#   cmake -DFILE=<path> -P tests/check_absent.cmake
if(EXISTS ${FILE})
  message(FATAL_ERROR "${FILE} exists: it must not have been created")
endif()
message(STATUS "${FILE}: absent, as expected")
