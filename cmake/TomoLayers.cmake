# The engine's layers. Each folder of the core is one library target and one layer, built on
# the layers below it only (an arrow points at a layer built on the one it leaves):
#
#   tomo_core -> tomo_operators -> tomo_preconditioners -> tomo_engine -> tomo_estimation
#       |                                ^                                       |
#       +------> tomo_fft ---------------+                              tomo_c <-+
#                   |
#                   +---> tomo_sim (and tomo_core; beside the real-time stack, not under it)
#
# (docs/architecture.md draws the same.)
# tomo_add_layer(NAME SOURCES file... HEADERS file... [LAYERS layer...]) builds the library
# NAME from the sources of the current folder, on the layers named (linked PUBLIC; their own
# layers come with them). HEADERS are its public headers (a FILE_SET, included as
# "folder/name.hpp" from the repository root). The folders a layer may include from, its own
# and those of every layer below it, are recorded for the `layering` test
# (cmake/check_layers.cmake), which fails on an include that points up or across.

function(tomo_add_layer name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "" "SOURCES;HEADERS;LAYERS")
  add_library(${name} ${arg_SOURCES})
  target_sources(${name} PUBLIC FILE_SET HEADERS BASE_DIRS ${PROJECT_SOURCE_DIR}
                 FILES ${arg_HEADERS})
  # The build's flags and warnings stay in the build; an installed layer asks only C++20.
  target_link_libraries(${name} PUBLIC $<BUILD_INTERFACE:tomo_flags> ${arg_LAYERS}
                        PRIVATE $<BUILD_INTERFACE:tomo_warnings>)
  target_compile_features(${name} PUBLIC cxx_std_20)
  # Position independent: the layers are linked into the shared C library (libtomo_c.so).
  set_target_properties(${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  file(RELATIVE_PATH folder ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  set(folders ${folder})
  foreach(layer IN LISTS arg_LAYERS)
    get_property(below GLOBAL PROPERTY TOMO_LAYER_FOLDERS_${layer})
    if(NOT below)
      message(FATAL_ERROR "tomo_add_layer(${name}): LAYERS names '${layer}', which is not a "
                          "layer defined before it")
    endif()
    list(APPEND folders ${below})
  endforeach()
  list(REMOVE_DUPLICATES folders)
  set_property(GLOBAL PROPERTY TOMO_LAYER_FOLDERS_${name} ${folders})
  list(JOIN folders "," allowed)
  set_property(GLOBAL APPEND PROPERTY TOMO_LAYER_TABLE "${folder}:${allowed}")
endfunction()

# Writes the table of layers (one line per folder: "folder:allowed,folders") for the test.
function(tomo_write_layer_table path)
  get_property(table GLOBAL PROPERTY TOMO_LAYER_TABLE)
  list(JOIN table "\n" text)
  file(WRITE ${path} "${text}\n")
endfunction()
