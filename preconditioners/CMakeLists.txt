# tomo_preconditioners: M^-1 for the conjugate gradient (identity, Jacobi, Fourier domain).
add_library(tomo_preconditioners INTERFACE)
target_link_libraries(tomo_preconditioners INTERFACE tomo_operators PkgConfig::FFTW3 PkgConfig::FFTW3F)
