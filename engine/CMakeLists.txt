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

# tomo_core: geometry and configuration. Knows nothing of operators or solvers.
add_library(tomo_core geometry.cpp config.cpp ${CMAKE_CURRENT_BINARY_DIR}/presets.cpp)
target_include_directories(tomo_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tomo_core PUBLIC Eigen3::Eigen tomo_flags PRIVATE yaml-cpp tomo_warnings)

# tomo_engine: the solver and the pieces the tools share, over operators and preconditioners.
add_library(tomo_engine warm_start.cpp reconstructor.cpp)
target_link_libraries(tomo_engine PUBLIC tomo_preconditioners PRIVATE tomo_warnings)

# Counting allocator for programs that report allocations per frame (tests, tomo run).
add_library(tomo_alloc_counter OBJECT alloc_counter.cpp)
target_include_directories(tomo_alloc_counter PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tomo_alloc_counter PRIVATE tomo_flags tomo_warnings)

# tomo_c: the C interface (engine/tomo_c.h) for RTCs written in C.
add_library(tomo_c STATIC c_api.cpp)
target_include_directories(tomo_c PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tomo_c PUBLIC tomo_engine PRIVATE tomo_warnings)

# tomo_analytic: the dense analytic tomographic error (paper Section 2.C), for small cases.
find_package(Boost REQUIRED)
add_library(tomo_analytic analytic.cpp)
target_link_libraries(tomo_analytic PUBLIC tomo_engine PRIVATE Boost::headers tomo_warnings)
