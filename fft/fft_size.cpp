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

}  // namespace tomo
