# tomo_preconditioners: M^-1 for the conjugate gradient (identity, Jacobi, Fourier domain).
add_library(tomo_preconditioners jacobi.cpp fftw_plan.cpp padded_fft.cpp fourier.cpp)
target_link_libraries(tomo_preconditioners PUBLIC tomo_operators PkgConfig::FFTW3 PkgConfig::FFTW3F
                      fftw3_omp fftw3f_omp PRIVATE tomo_warnings)
