# tomo_sim: von Karman phase screens, frozen-flow atmosphere, geometric SH-WFS telemetry.
# Used by the tools and the tests; the real-time engine does not depend on it.
find_package(Boost REQUIRED)  # headers only: Boost.Math for the structure-function tests
tomo_add_layer(tomo_sim
  SOURCES phase_screen.cpp atmosphere.cpp telemetry.cpp
  HEADERS phase_screen.hpp atmosphere.hpp telemetry.hpp
  LAYERS tomo_fft tomo_core)
target_link_libraries(tomo_sim PUBLIC OpenMP::OpenMP_CXX Boost::headers)
