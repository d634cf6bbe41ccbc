# tomo_c: the C interface (c_api/tomo_c.h) over the real-time reconstructor and its estimator
# thread, for RTCs in C.
tomo_add_layer(tomo_c
  SOURCES c_api.cpp
  HEADERS tomo_c.h
  LAYERS tomo_estimation tomo_engine tomo_preconditioners tomo_operators tomo_fft tomo_core)

# tomo_c_shared: the same as a shared library, libtomo_c.so, with the whole engine linked in
# (a C program, ctypes or cffi loads it alone). It exports the C interface only (tomo_*,
# exports.map). Its soname's number is that of the binary interface: it changes only when a
# published function or field changes, never for what a version of tomo_c.h appends (functions,
# enum values, struct fields behind struct_size), which programs built against an older
# header run with unchanged.
add_library(tomo_c_shared SHARED c_api.cpp)
set(tomo_c_soversion 1)
set_target_properties(tomo_c_shared PROPERTIES OUTPUT_NAME tomo_c VERSION ${PROJECT_VERSION}
                      SOVERSION ${tomo_c_soversion})
target_include_directories(tomo_c_shared INTERFACE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tomo>)
target_link_libraries(tomo_c_shared PRIVATE tomo_estimation $<BUILD_INTERFACE:tomo_flags>
                      $<BUILD_INTERFACE:tomo_warnings>)
target_link_options(tomo_c_shared PRIVATE
                    -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/exports.map
                    -Wl,--no-undefined)
set_property(TARGET tomo_c_shared APPEND PROPERTY LINK_DEPENDS
             ${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
