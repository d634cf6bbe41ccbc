cmake_minimum_required(VERSION 3.25)
project(tomo VERSION 0.1.0 LANGUAGES C CXX)

option(TOMO_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TOMO_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(TOMO_BUILD_TOOLS "Build the tomo command-line program" ON)
option(TOMO_NATIVE "Optimise for the building machine's CPU (-march=native)" OFF)
option(TOMO_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(TOMO_SANITIZE_THREAD "Build with ThreadSanitizer (not with TOMO_SANITIZE)" OFF)
option(TOMO_WERROR "Treat warnings as errors (CI)" OFF)
option(TOMO_BUILD_PYTHON "Build the Python module tomoao (needs pybind11 and numpy)" ON)

set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(GNUInstallDirs)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(yaml-cpp REQUIRED)
find_package(PkgConfig REQUIRED)
# Debian's FFTW ships no CMake package config that works (FFTW/fftw3#130): use pkg-config.
pkg_check_modules(FFTW3 REQUIRED IMPORTED_TARGET fftw3)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)

# Warnings and optimisation flags live on an interface target, not in global flags.
add_library(tomo_warnings INTERFACE)
target_compile_options(tomo_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                       -Wno-sign-conversion
                       # GCC 12 reports false positives inside Eigen's AVX-512 kernels:
                       -Wno-maybe-uninitialized
                       # and flags the members that a C++20 designated initializer leaves to
                       # their defaults (e.g. `{.threads = 2}` of an options struct) when they
                       # are of class type:
                       -Wno-missing-field-initializers)
if(TOMO_WERROR)
  target_compile_options(tomo_warnings INTERFACE -Werror)
endif()
add_library(tomo_flags INTERFACE)
target_compile_features(tomo_flags INTERFACE cxx_std_20)
target_compile_options(tomo_flags INTERFACE $<$<CONFIG:Release>:-O3>)
if(TOMO_NATIVE)
  target_compile_options(tomo_flags INTERFACE -march=native)
endif()
if(TOMO_SANITIZE)
  target_compile_options(tomo_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(tomo_flags INTERFACE -fsanitize=address,undefined)
endif()
if(TOMO_SANITIZE_THREAD)
  if(TOMO_SANITIZE)
    message(FATAL_ERROR "TOMO_SANITIZE_THREAD and TOMO_SANITIZE cannot be combined")
  endif()
  target_compile_options(tomo_flags INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(tomo_flags INTERFACE -fsanitize=thread)
endif()

# The layers, each a folder and a library target (cmake/TomoLayers.cmake has the picture).
include(cmake/TomoLayers.cmake)
add_subdirectory(core)             # tomo_core: types, geometry, configuration, turbulence
add_subdirectory(fft)              # tomo_fft: FFTW plans, wisdom, padded transforms
add_subdirectory(operators)        # tomo_operators: the matrix-free operators
add_subdirectory(preconditioners)  # tomo_preconditioners: identity, Jacobi, FD; the factory
add_subdirectory(engine)           # tomo_engine: PCG, warm starts, the real-time reconstructor
add_subdirectory(estimation)       # tomo_estimation: wind and profile estimators
add_subdirectory(c_api)            # tomo_c: the C interface
add_subdirectory(sim)              # tomo_sim: atmosphere and WFS telemetry (tools, tests)
add_subdirectory(io)               # tomo_io: FITS files (tools, Python)
tomo_write_layer_table(${CMAKE_BINARY_DIR}/layers.txt)

if(TOMO_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
# tomoao, the Python module. Not in a sanitizer build: the interpreter is not instrumented,
# and an instrumented module cannot be loaded into it.
if(TOMO_BUILD_PYTHON AND NOT TOMO_SANITIZE AND NOT TOMO_SANITIZE_THREAD)
  add_subdirectory(python)
endif()
include(cmake/TomoInstall.cmake)  # cmake --install: headers, libraries, package files

if(TOMO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TOMO_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
