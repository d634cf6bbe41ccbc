# tomo_core: the bottom layer. Types and units, the geometry and its configuration (YAML), the
# embedded presets and the turbulence spectrum. Knows nothing of operators, FFTs or solvers.

# Embedded presets: configs/*.yaml compiled into the library, so that `tomo info NAME` works
# from any directory.
file(GLOB TOMO_PRESETS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/*.yaml)
# An edited preset configures again (the glob alone sees only added or removed files).
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${TOMO_PRESETS})
set(TOMO_PRESET_ENTRIES "")
foreach(preset ${TOMO_PRESETS})
  get_filename_component(name ${preset} NAME_WE)
  file(READ ${preset} text)
  string(APPEND TOMO_PRESET_ENTRIES "    {\"${name}\", R\"tomo_yaml(${text})tomo_yaml\"},\n")
endforeach()
configure_file(presets.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/presets.cpp @ONLY)

# The commit the build is made from: cmake/git_commit.cmake writes it (with "-dirty" for
# uncommitted changes to tracked files) into a header at every build.
find_package(Git QUIET)
set(TOMO_COMMIT_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/tomo_commit.h)
add_custom_target(tomo_git_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUTPUT=${TOMO_COMMIT_HEADER}
          -DGIT=${GIT_EXECUTABLE} -P ${PROJECT_SOURCE_DIR}/cmake/git_commit.cmake
  BYPRODUCTS ${TOMO_COMMIT_HEADER}
  COMMENT "The git commit of the build")
set_source_files_properties(version.cpp PROPERTIES COMPILE_DEFINITIONS
  "TOMO_PROJECT_VERSION=\"${PROJECT_VERSION}\"" OBJECT_DEPENDS ${TOMO_COMMIT_HEADER})

tomo_add_layer(tomo_core
  SOURCES geometry.cpp spot.cpp config.cpp turbulence.cpp version.cpp ${CMAKE_CURRENT_BINARY_DIR}/presets.cpp
  HEADERS types.hpp geometry.hpp spot.hpp config.hpp turbulence.hpp version.hpp adaptive_split.hpp)
target_link_libraries(tomo_core PUBLIC Eigen3::Eigen PRIVATE yaml-cpp)
add_dependencies(tomo_core tomo_git_commit)
target_include_directories(tomo_core PRIVATE $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>)
