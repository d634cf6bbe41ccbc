// IEEE half precision for the FD preconditioner's stored factors (FourierPreconditioner<float>).
//
// encode() rounds to nearest even from float(x), as the x86 F16C instruction does, except that
// magnitudes below 2^-14 (half's subnormals) become zero: the stored values are those of a
// unit triangular factor, so that is an absolute error under 6.1e-5, and every stored value is
// zero or normal. It runs at set-up only, in software, so the stored bits are the same in every
// build. widen8() converts 8 stored values to float: with F16C where the build has it, else
// with widen8_portable(), which gives the same floats on zero and normal values.
#pragma once

#include <bit>
#include <cstdint>

#ifdef __F16C__
#include <immintrin.h>
#endif

namespace tomo::half {

inline std::uint16_t encode(double x) {
  const auto bits = std::bit_cast<std::uint32_t>(float(x));
  const auto sign = std::uint16_t((bits >> 16) & 0x8000u);
  const int exponent = int((bits >> 23) & 0xffu) - 127 + 15;
  const std::uint32_t mantissa = bits & 0x7fffffu;
  if (exponent <= 0) return sign;                            // below 2^-14: zero
  if (exponent >= 31) return std::uint16_t(sign | 0x7c00u);  // infinity (callers check range)
  auto h = std::uint32_t(exponent) << 10 | mantissa >> 13;
  const std::uint32_t rest = mantissa & 0x1fffu;
  if (rest > 0x1000u || (rest == 0x1000u && (h & 1u) != 0)) ++h;  // carries into the exponent
  return std::uint16_t(sign | h);
}

// Zero or normal values only (encode's): the exponent's bias and the significand moved into
// place.
inline void widen8_portable(const std::uint16_t* from, float* to) {
#pragma omp simd
  for (int w = 0; w < 8; ++w) {
    const std::uint32_t h = from[w];
    const std::uint32_t magnitude = h & 0x7fffu;
    const std::uint32_t bits =
        (h & 0x8000u) << 16 | (magnitude != 0 ? (magnitude << 13) + ((127u - 15u) << 23) : 0u);
    to[w] = std::bit_cast<float>(bits);
  }
}

inline void widen8(const std::uint16_t* from, float* to) {
#ifdef __F16C__
  _mm256_storeu_ps(to, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(from))));
#else
  widen8_portable(from, to);
#endif
}

}  // namespace tomo::half
