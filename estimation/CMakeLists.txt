# tomo_estimation: what the model is estimated from, beside the real-time loop. The wind of
# each layer from the temporal correlation of the reconstructed layers (wind.hpp, the paper's
# Section 4), and the turbulence profile from the cross-covariances of the WFS slopes, with
# the winds of their temporal cross-covariances (slodar.hpp). On the engine, below the C
# interface, which runs them on an estimator thread.
tomo_add_layer(tomo_estimation
  SOURCES wind.cpp slodar.cpp online.cpp
  HEADERS wind.hpp slodar.hpp online.hpp
  LAYERS tomo_engine tomo_preconditioners tomo_operators tomo_fft tomo_core)
find_package(Threads REQUIRED)
target_link_libraries(tomo_estimation PUBLIC Threads::Threads)
