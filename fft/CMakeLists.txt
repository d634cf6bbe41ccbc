# tomo_fft: FFTW underneath everything that transforms: plans made under one planner lock,
# wisdom files, aligned buffers, the batched zero-padded transforms and FFT-friendly sizes.
tomo_add_layer(tomo_fft
  SOURCES fftw_plan.cpp padded_fft.cpp fft_size.cpp
  HEADERS fftw_plan.hpp padded_fft.hpp fft_size.hpp
  LAYERS tomo_core)
target_link_libraries(tomo_fft PUBLIC PkgConfig::FFTW3 PkgConfig::FFTW3F fftw3_omp fftw3f_omp
                      OpenMP::OpenMP_CXX)
