# Writes OUTPUT, a header defining TOMO_GIT_COMMIT: the git commit of SOURCE_DIR (12 hex digits),
# with "-dirty" when tracked files differ from it, or "unknown" outside a git checkout. Run at
# every build (core/CMakeLists.txt), it rewrites the header only when the text changes, so
# that a build recompiles version.cpp only then.
#   cmake -DSOURCE_DIR=<repository> -DOUTPUT=<header> [-DGIT=<git>] -P cmake/git_commit.cmake
set(commit unknown)
if(GIT AND EXISTS ${SOURCE_DIR}/.git)
  execute_process(COMMAND ${GIT} rev-parse --short=12 HEAD WORKING_DIRECTORY ${SOURCE_DIR}
                  OUTPUT_VARIABLE head OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE failed ERROR_QUIET)
  if(NOT failed)
    set(commit ${head})
    execute_process(COMMAND ${GIT} status --porcelain --untracked-files=no
                    WORKING_DIRECTORY ${SOURCE_DIR} OUTPUT_VARIABLE changes ERROR_QUIET)
    if(NOT changes STREQUAL "")
      set(commit ${commit}-dirty)
    endif()
  endif()
endif()
set(text "// Written by cmake/git_commit.cmake at build time.\n#define TOMO_GIT_COMMIT \"${commit}\"\n")
set(old "")
if(EXISTS ${OUTPUT})
  file(READ ${OUTPUT} old)
endif()
if(NOT old STREQUAL text)
  file(WRITE ${OUTPUT} "${text}")
endif()
