# tomo_core: the bottom layer. Types and units, the geometry and its configuration (YAML), the
# embedded presets and the turbulence spectrum. Knows nothing of operators, FFTs or solvers.

# Embedded presets: configs/*.yaml compiled into the library, so that `tomo info NAME` works
# from any directory.
file(GLOB TOMO_PRESETS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/*.yaml)
set(TOMO_PRESET_ENTRIES "")
foreach(preset ${TOMO_PRESETS})
  get_filename_component(name ${preset} NAME_WE)
  file(READ ${preset} text)
  string(APPEND TOMO_PRESET_ENTRIES "    {\"${name}\", R\"tomo_yaml(${text})tomo_yaml\"},\n")
endforeach()
configure_file(presets.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/presets.cpp @ONLY)

# The commit the build is configured from: git's HEAD, and a re-configuration whenever HEAD or
# the branch it names moves (so that the commit is never stale after a build).
set(TOMO_GIT_COMMIT unknown)
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS ${PROJECT_SOURCE_DIR}/.git)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE head
                  OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE failed ERROR_QUIET)
  if(NOT failed)
    set(TOMO_GIT_COMMIT ${head})
  endif()
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --absolute-git-dir
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE git_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  foreach(ref HEAD packed-refs)
    if(EXISTS ${git_dir}/${ref})
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${git_dir}/${ref})
    endif()
  endforeach()
  file(STRINGS ${git_dir}/HEAD head_ref REGEX "^ref: ")
  if(head_ref)
    string(REGEX REPLACE "^ref: " "" head_ref "${head_ref}")
    if(EXISTS ${git_dir}/${head_ref})
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${git_dir}/${head_ref})
    endif()
  endif()
endif()
set_source_files_properties(version.cpp PROPERTIES COMPILE_DEFINITIONS
  "TOMO_PROJECT_VERSION=\"${PROJECT_VERSION}\";TOMO_GIT_COMMIT=\"${TOMO_GIT_COMMIT}\"")

tomo_add_layer(tomo_core
  SOURCES geometry.cpp config.cpp turbulence.cpp version.cpp ${CMAKE_CURRENT_BINARY_DIR}/presets.cpp
  HEADERS types.hpp geometry.hpp config.hpp turbulence.hpp version.hpp)
target_link_libraries(tomo_core PUBLIC Eigen3::Eigen PRIVATE yaml-cpp)
set(TOMO_GIT_COMMIT ${TOMO_GIT_COMMIT} PARENT_SCOPE)  # for the tests of the version
