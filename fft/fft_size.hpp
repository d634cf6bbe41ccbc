// Transform sizes FFTW handles fast: even numbers whose only prime factors are 2, 3, 5 and 7.
#pragma once

namespace tomo {

// The smallest even n' >= max(n, at_least) whose prime factors are 2, 3, 5 and 7 only.
int fft_friendly_size(int n, int at_least = 2);

}  // namespace tomo
