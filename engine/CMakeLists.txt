# tomo_engine: the top of the real-time core. PCG, warm starts, the slope history and the
# real-time reconstructor.
tomo_add_layer(tomo_engine
  SOURCES slope_history.cpp warm_start.cpp reconstructor.cpp
  HEADERS pcg_solver.hpp slope_history.hpp warm_start.hpp reconstructor.hpp
  LAYERS tomo_preconditioners tomo_operators tomo_fft tomo_core)
