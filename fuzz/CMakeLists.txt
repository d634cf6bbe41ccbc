# The libFuzzer harnesses (docs/fuzzing.md), a build of their own beside the project's:
#   cmake -S fuzz -B build/fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang
#   cmake --build build/fuzz -j2
# (scripts/fuzz.sh does both and runs them). The project is included as a subdirectory with
# its tests, benchmarks, tools and Python module off; only the libraries the harnesses link
# are built. Everything is compiled with clang's coverage instrumentation for libFuzzer
# (-fsanitize=fuzzer-no-link), AddressSanitizer and UBSan; UBSan aborts on its first report,
# so that libFuzzer sees it as a crash.
cmake_minimum_required(VERSION 3.25)
project(tomo_fuzz LANGUAGES C CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz build needs clang (libFuzzer): configure with "
                      "-DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang")
endif()

# Optimised, with debug information and assertions on (no NDEBUG: Eigen's checks stay).
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g")

set(TOMO_FUZZ_SANITIZERS "address,undefined")
set(fuzz_flags -fsanitize=fuzzer-no-link,${TOMO_FUZZ_SANITIZERS} -fno-sanitize-recover=all
               -fno-omit-frame-pointer
               # The project's warning flags are GCC's; clang does not know some of them.
               -Wno-unknown-warning-option
               # clang does not vectorise some `omp simd` loops of the instrumented build.
               -Wno-pass-failed)
list(JOIN fuzz_flags " " fuzz_flags)
string(APPEND CMAKE_C_FLAGS " ${fuzz_flags}")
string(APPEND CMAKE_CXX_FLAGS " ${fuzz_flags}")

# The project, libraries only (its options, top-level CMakeLists.txt).
set(TOMO_BUILD_TESTS OFF)
set(TOMO_BUILD_BENCH OFF)
set(TOMO_BUILD_TOOLS OFF)
set(TOMO_BUILD_PYTHON OFF)
set(TOMO_NATIVE OFF)
set(TOMO_SANITIZE OFF)  # the sanitizers are set above, for every target
add_subdirectory(.. tomo EXCLUDE_FROM_ALL)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# One program per harness: NAME_fuzz from NAME_fuzz.cpp.
function(tomo_add_fuzzer name)
  add_executable(${name}_fuzz ${name}_fuzz.cpp)
  target_link_libraries(${name}_fuzz PRIVATE ${ARGN})
  target_compile_features(${name}_fuzz PRIVATE cxx_std_20)
  target_compile_options(${name}_fuzz PRIVATE -fsanitize=fuzzer -Wall -Wextra)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
endfunction()

tomo_add_fuzzer(config tomo_core)
tomo_add_fuzzer(overrides tomo_core)
tomo_add_fuzzer(slopes tomo_c)
tomo_add_fuzzer(fits tomo_io tomo_core)
