#include "fft/fft_size.hpp"

#include <algorithm>

namespace tomo {

int fft_friendly_size(int n, int at_least) {
  for (int m = std::max(at_least, n + (n & 1));; m += 2) {
    int r = m;
    for (int p : {2, 3, 5, 7})
      while (r % p == 0) r /= p;
    if (r == 1) return m;
  }
}

int fft_fast_size(int n) {
  // Measured with FFTW 3.3.10 (Debian), float, 8 transforms per plan: complex transforms
  // of these sizes cost at most 0.9 ns per point under FFTW_ESTIMATE on the machine of
  // bench/RESULTS.md, and real ones with their output strided by the size are not slowed by
  // cache conflicts as they are on 256 and beyond.
  static constexpr int kFast[] = {64, 80, 96, 120, 128, 144, 160, 192, 200, 240, 320, 400, 800};
  const int friendly = fft_friendly_size(n);
  for (const int m : kFast)
    if (m >= n) return 5 * m <= 6 * friendly ? m : friendly;
  return friendly;
}

}  // namespace tomo
