# tomo_sim: von Karman phase screens, frozen-flow atmosphere, geometric SH-WFS telemetry.
# Used by the tools and the tests; the real-time engine does not depend on it.
find_package(Boost REQUIRED)  # headers only: Boost.Math for the structure-function tests
add_library(tomo_sim phase_screen.cpp atmosphere.cpp telemetry.cpp)
target_link_libraries(tomo_sim PUBLIC tomo_core OpenMP::OpenMP_CXX Boost::headers
                      PRIVATE PkgConfig::FFTW3 tomo_preconditioners tomo_warnings)
