// Von Karman phase screens by the FFT method with subharmonics (simulation truth only; the
// real-time engine never uses this).
//
// OPD power spectrum (metres^2 per (cycles/m)^2), f in cycles per metre, r0 at lambda0 = 500 nm:
//
//   Phi(f) = 0.023 r0^(-5/3) (lambda0 / 2 pi)^2 fraction (f^2 + L0^-2)^(-11/6)
//
// (tomo::von_karman_psd, core/turbulence.hpp).
//
// Normalisation. The screen is L = n dx on a side, frequency spacing df = 1/L. With a_k, b_k
// independent N(0, 1) and c_k = (a_k + i b_k) sqrt(Phi(f_k)) df,
//
//   opd(x) = Re sum_k c_k exp(2 pi i f_k . x),   f_k = (kx, ky) df,  kx, ky in [-n/2, n/2),
//
// computed with one backward complex FFT (exp(+2 pi i k i / n)), c_0 = 0 (no piston). Then
// E[opd(x) opd(x')] = sum_k Phi(f_k) df^2 cos(2 pi f_k . (x - x')), the Riemann sum of the
// covariance integral: E|c_k|^2 = 2 Phi df^2 and the real part keeps half of it.
//
// Subharmonics (Lane, Glindemann & Dainty 1992; Johansson & Gavel 1994): the FFT grid leaves
// out the cell |fx|, |fy| < df/2 around f = 0. Level p = 1, 2, 3 splits the cell left over by
// the previous level into 3 x 3 cells of side df_p = df / 3^p and adds the 8 outer ones,
//
//   opd_sh(x) = Re sum_p sum_{(m, n) != 0, |m|,|n| <= 1} c_pmn exp(2 pi i df_p (m x + n y)),
//   c_pmn = (a + i b) sqrt(Phi(df_p (m, n))) df_p,
//
// and the mean of opd_sh over the screen's nodes is removed, so the whole screen has zero mean.
// The subharmonics are not periodic over L: with them, the screen is continuous everywhere
// except across the seam between node n - 1 and node 0 (x = 0 and y = 0 modulo L), where the
// low-order part jumps. Users should keep their samples away from the seam (the atmosphere
// centres its footprints on the screen, see atmosphere.hpp). Without subharmonics the screen
// is exactly periodic.
//
// Random draws come from std::mt19937_64 seeded with `seed`, Gaussian by Box-Muller (our own,
// so that screens are the same on every standard library): first the FFT coefficients in
// linear index order (a, then b), then the subharmonics level by level.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace tomo::sim {

// A periodic n x n screen of OPD (metres); node (i, j) is at (i dx, j dx), linear index
// j n + i (x fastest).
struct PhaseScreen {
  int n = 0;
  double dx = 1.0;
  std::vector<double> opd;

  [[nodiscard]] double& at(int i, int j) { return opd[std::size_t(j) * n + i]; }
  [[nodiscard]] double at(int i, int j) const { return opd[std::size_t(j) * n + i]; }
  // Bilinear interpolation at (x, y) metres, wrapping periodically (any sign, any size).
  [[nodiscard]] double sample(double x, double y) const;
};

// A screen of n x n nodes spaced dx metres for the part `fraction` of the Cn2 of an atmosphere
// of Fried parameter r0_500nm (metres at 500 nm) and outer scale `outer_scale` (metres).
// With 2 <= period < n, the FFT part is drawn on period x period nodes (L = period dx above)
// and tiled over the n x n screen, and the subharmonics of its missing cell are evaluated on
// the whole screen (so the statistics are the same at separations under L, for a cost of
// period^2 draws and transforms instead of n^2; the boiling atmosphere's innovations). 0: n.
PhaseScreen make_von_karman_screen(int n, double dx, double r0_500nm, double outer_scale,
                                   double fraction, std::uint64_t seed, bool subharmonics = true,
                                   int period = 0);

// Deterministic helpers shared by the simulation: a 64-bit mixer (splitmix64) to derive
// seeds, and a standard normal generator by Box-Muller on std::mt19937_64.
std::uint64_t mix_seed(std::uint64_t a, std::uint64_t b);

class NormalGenerator {
 public:
  explicit NormalGenerator(std::uint64_t seed) : engine_(seed) {}
  double operator()();  // one N(0, 1) draw

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace tomo::sim
