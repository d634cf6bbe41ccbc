# tomo_preconditioners: M^-1 for the conjugate gradient (identity, Jacobi, Fourier domain) and
# the one factory that builds any of them by name.
tomo_add_layer(tomo_preconditioners
  SOURCES jacobi.cpp fourier.cpp preconditioner.cpp
  HEADERS identity.hpp jacobi.hpp fourier.hpp preconditioner.hpp
  LAYERS tomo_operators tomo_fft tomo_core)
