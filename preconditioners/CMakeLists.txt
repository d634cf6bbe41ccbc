# tomo_preconditioners: M^-1 for the conjugate gradient (identity, Jacobi, Fourier domain, two-level) and
# the one factory that builds any of them by name.
tomo_add_layer(tomo_preconditioners
  SOURCES jacobi.cpp fourier.cpp two_level.cpp preconditioner.cpp
  HEADERS identity.hpp jacobi.hpp fourier.hpp two_level.hpp preconditioner.hpp
  LAYERS tomo_operators tomo_fft tomo_core)
