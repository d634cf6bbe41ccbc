# tomo --version prints the project's version and the commit of the sources it was built from:
# the one git names now (with -dirty for uncommitted changes to tracked files), or "unknown"
# outside a git checkout.
#   cmake -DTOMO=<tomo> -DVERSION=<project version> -DSOURCE_DIR=<repository> [-DGIT=<git>]
#         -P tests/check_commit.cmake
execute_process(COMMAND ${TOMO} --version OUTPUT_VARIABLE out RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "tomo --version failed (${rc})")
endif()
set(expected unknown)
if(GIT AND EXISTS ${SOURCE_DIR}/.git)
  execute_process(COMMAND ${GIT} rev-parse --short=12 HEAD WORKING_DIRECTORY ${SOURCE_DIR}
                  OUTPUT_VARIABLE expected OUTPUT_STRIP_TRAILING_WHITESPACE)
  execute_process(COMMAND ${GIT} status --porcelain --untracked-files=no
                  WORKING_DIRECTORY ${SOURCE_DIR} OUTPUT_VARIABLE changes)
  if(NOT changes STREQUAL "")
    set(expected ${expected}-dirty)
  endif()
endif()
if(NOT out STREQUAL "tomo ${VERSION} (commit ${expected})\n")
  message(FATAL_ERROR "tomo --version printed '${out}', expected 'tomo ${VERSION} (commit "
                      "${expected})': a build older than the sources? (rebuild)")
endif()
message(STATUS "tomo --version: ${out}")
