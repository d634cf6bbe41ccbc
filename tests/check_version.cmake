# The version of CITATION.cff is project()'s (the one the tomo program, the Python module, the
# CMake package and tomo.pc show).   cmake -DFILE=CITATION.cff -DVERSION=x.y.z -P ...
file(STRINGS ${FILE} lines REGEX "^version:")
if(NOT lines STREQUAL "version: ${VERSION}")
  message(FATAL_ERROR "${FILE}: '${lines}', expected 'version: ${VERSION}' (project()'s)")
endif()
message(STATUS "version ${VERSION} everywhere")
