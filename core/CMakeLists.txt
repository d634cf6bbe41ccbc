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

tomo_add_layer(tomo_core
  SOURCES geometry.cpp config.cpp turbulence.cpp ${CMAKE_CURRENT_BINARY_DIR}/presets.cpp
  HEADERS types.hpp geometry.hpp config.hpp turbulence.hpp)
target_link_libraries(tomo_core PUBLIC Eigen3::Eigen PRIVATE yaml-cpp)
