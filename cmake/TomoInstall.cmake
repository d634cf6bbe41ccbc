# The install: public headers under include/tomo/ (each layer's HEADERS file set, included as
# "folder/name.hpp" with include/tomo on the include path), the static libraries of the layers,
# the shared C library libtomo_c.so (the C interface with the whole engine linked in, so a C
# program, ctypes or cffi loads it alone), the tomo program, the presets, a CMake package
# (find_package(tomo): tomo::core, tomo::fft, tomo::operators, tomo::preconditioners,
# tomo::engine, tomo::sim, tomo::c, tomo::c_static) and a pkg-config file (tomo.pc, for the
# C library).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(TOMO_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/tomo)
foreach(layer core fft operators preconditioners engine sim)
  set_target_properties(tomo_${layer} PROPERTIES EXPORT_NAME ${layer})
endforeach()
set_target_properties(tomo_c PROPERTIES EXPORT_NAME c_static)
set_target_properties(tomo_c_shared PROPERTIES EXPORT_NAME c)

# Two export sets: the shared C library (no dependency a C program must find) and the C++
# layers (Eigen, OpenMP, FFTW, yaml-cpp, Boost), which tomoConfig.cmake loads when the
# project using it enables C++.
install(TARGETS tomo_c_shared EXPORT tomoCTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS tomo_core tomo_fft tomo_operators tomo_preconditioners tomo_engine
                tomo_estimation tomo_sim tomo_c
        EXPORT tomoTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
        FILE_SET HEADERS DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/tomo)
install(EXPORT tomoCTargets NAMESPACE tomo:: DESTINATION ${TOMO_INSTALL_CMAKEDIR})
install(EXPORT tomoTargets NAMESPACE tomo:: DESTINATION ${TOMO_INSTALL_CMAKEDIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/tomoConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/tomoConfig.cmake
                              INSTALL_DESTINATION ${TOMO_INSTALL_CMAKEDIR})
# 0.x: a minor version may change the C++ interface.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/tomoConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/tomoConfig.cmake ${PROJECT_BINARY_DIR}/tomoConfigVersion.cmake
        DESTINATION ${TOMO_INSTALL_CMAKEDIR})

configure_file(${PROJECT_SOURCE_DIR}/cmake/tomo.pc.in ${PROJECT_BINARY_DIR}/tomo.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/tomo.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

install(DIRECTORY ${PROJECT_SOURCE_DIR}/configs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tomo/configs
        FILES_MATCHING PATTERN "*.yaml")
if(TARGET tomo)
  install(TARGETS tomo RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
