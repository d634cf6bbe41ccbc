// Transform sizes FFTW handles fast: even numbers whose only prime factors are 2, 3, 5 and 7,
// and among them the ones whose FFTW_ESTIMATE plans run fast.
#pragma once

namespace tomo {

// The smallest even n' >= max(n, at_least) whose prime factors are 2, 3, 5 and 7 only.
int fft_friendly_size(int n, int at_least = 2);

// The size for a 2-D grid of FFTW_ESTIMATE transforms holding n points along an axis: the
// smallest of the sizes whose estimated plans are fast (64, 80, 96, 120, 128, 144, 160, 192,
// 200, 240, 320, 400, 800) that is at least n and at most 1.2 x fft_friendly_size(n); else
// fft_friendly_size(n). On other sizes FFTW's estimated plans can be 1.5-2.5x slower per
// point than its measured ones (180, 360: bench/RESULTS.md, "FFT sizes"), while on these
// they are within about 1.2x, so a slightly larger grid is often the faster one.
int fft_fast_size(int n);

}  // namespace tomo
