// Phase screens: von Karman structure function (with and without subharmonics), periodic
// bilinear sampling, determinism.
#include "sim/phase_screen.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <boost/math/special_functions/bessel.hpp>
#include <boost/math/special_functions/gamma.hpp>
#include <cmath>
#include <cstdio>
#include <vector>

#include "core/types.hpp"

namespace tomo::sim {
namespace {

// Theoretical von Karman OPD structure function, m^2:
//   D(r) = (lambda0/2pi)^2 fraction 0.17253 (L0/r0)^(5/3)
//          [1 - (2^(1/6)/Gamma(5/6)) (2 pi r/L0)^(5/6) K_{5/6}(2 pi r/L0)]
double von_karman_structure(double r, double r0, double outer_scale, double fraction) {
  const double k = kR0Wavelength / (2.0 * kPi);
  const double z = 2.0 * kPi * r / outer_scale;
  const double bracket = 1.0 - std::pow(2.0, 1.0 / 6.0) / boost::math::tgamma(5.0 / 6.0) *
                                   std::pow(z, 5.0 / 6.0) * boost::math::cyl_bessel_k(5.0 / 6.0, z);
  return k * k * fraction * 0.17253 * std::pow(outer_scale / r0, 5.0 / 3.0) * bracket;
}

double kolmogorov_structure(double r, double r0, double fraction) {
  const double k = kR0Wavelength / (2.0 * kPi);
  return k * k * fraction * 6.88 * std::pow(r / r0, 5.0 / 3.0);
}

// Structure function estimate at separations `seps` (nodes): the mean of (s(a + k) - s(a))^2
// over the node pairs k apart along x and along y that do not cross the seam, one estimate per
// screen (seeds 1 .. n_seeds); returns the mean over screens and its standard error.
struct Estimate {
  std::vector<double> mean, std_error;
};

Estimate measured_structure(int n, double dx, double r0, double outer_scale, double fraction,
                            int n_seeds, bool subharmonics, const std::vector<int>& seps,
                            int period = 0) {
  std::vector<double> sum(seps.size(), 0.0), sum2(seps.size(), 0.0);
  for (int seed = 1; seed <= n_seeds; ++seed) {
    const PhaseScreen s = make_von_karman_screen(n, dx, r0, outer_scale, fraction,
                                                 std::uint64_t(seed), subharmonics, period);
    for (std::size_t q = 0; q < seps.size(); ++q) {
      const int k = seps[q];
      double acc = 0.0;
      for (int j = 0; j < n; ++j)
        for (int i = 0; i + k < n; ++i) {
          const double ex = s.at(i + k, j) - s.at(i, j);
          const double ey = s.at(j, i + k) - s.at(j, i);
          acc += ex * ex + ey * ey;
        }
      const double d = acc / (2.0 * n * (n - k));
      sum[q] += d;
      sum2[q] += d * d;
    }
  }
  Estimate e;
  for (std::size_t q = 0; q < seps.size(); ++q) {
    const double mean = sum[q] / n_seeds;
    const double var = std::max(0.0, sum2[q] / n_seeds - mean * mean);
    e.mean.push_back(mean);
    e.std_error.push_back(std::sqrt(var / (n_seeds - 1.0)));
  }
  return e;
}

// The boiling atmosphere's innovations: the FFT part on a tile of side P repeated over the
// screen, the subharmonics of the tile's missing cell over the whole screen. Without
// subharmonics the screen repeats exactly; with them its structure function at separations
// under P is the von Karman one, as for a screen of side P (same tolerance as above).
TEST(PhaseScreen, TiledScreensRepeatAndKeepTheStructureFunction) {
  const int n = 160, period = 64, n_seeds = 150;
  const double dx = 0.05, r0 = 0.15, outer = 30.0, fraction = 0.6;
  const PhaseScreen bare = make_von_karman_screen(n, dx, r0, outer, fraction, 3, false, period);
  ASSERT_EQ(bare.n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i + period < n; ++i) {
      ASSERT_EQ(bare.at(i + period, j), bare.at(i, j));
      ASSERT_EQ(bare.at(j, i + period), bare.at(j, i));
    }
  const std::vector<int> seps = {3, 8, 16};  // up to P / 4, as above
  const Estimate tiled =
      measured_structure(n, dx, r0, outer, fraction, n_seeds, true, seps, period);
  for (std::size_t q = 0; q < seps.size(); ++q) {
    const double theory = von_karman_structure(seps[q] * dx, r0, outer, fraction);
    EXPECT_NEAR(tiled.mean[q] / theory, 1.0, 0.12) << "r = " << seps[q] * dx;
  }
  EXPECT_THROW((void)make_von_karman_screen(n, dx, r0, outer, fraction, 3, true, n + 2),
               std::invalid_argument);
  EXPECT_THROW((void)make_von_karman_screen(n, dx, r0, outer, fraction, 3, true, 1),
               std::invalid_argument);
}

TEST(PhaseScreen, TheoreticalStructureFunctionTendsToKolmogorov) {
  // For r << L0, D = 6.88 (r/r0)^(5/3) [1 - c (r/L0)^(1/3) + ...]: extrapolate two small
  // separations to r/L0 -> 0. This checks the constant 0.17253 and the bracket.
  const double r0 = 0.15, outer = 30.0;
  const double r1 = 1e-6 * outer, r2 = 1e-5 * outer;
  const double q1 = von_karman_structure(r1, r0, outer, 1.0) / kolmogorov_structure(r1, r0, 1.0);
  const double q2 = von_karman_structure(r2, r0, outer, 1.0) / kolmogorov_structure(r2, r0, 1.0);
  const double a1 = std::cbrt(r1 / outer), a2 = std::cbrt(r2 / outer);
  const double q0 = (q1 * a2 - q2 * a1) / (a2 - a1);
  std::printf("D_vK / 6.88 (r/r0)^(5/3): %.5f at r/L0 = 1e-6, %.5f at 1e-5, %.5f extrapolated\n",
              q1, q2, q0);
  EXPECT_NEAR(q0, 1.0, 2e-3);
  EXPECT_LT(q2, q1);
  EXPECT_LT(q1, 1.0);
  // Large separations saturate at twice the variance: D(r) grows monotonically.
  EXPECT_LT(von_karman_structure(10.0, r0, outer, 1.0), von_karman_structure(20.0, r0, outer, 1.0));
}

// A 6.4 m screen (dx = 5 cm) for L0 = 30 m: most of the large-scale power lies below the FFT
// grid's lowest frequency 1/L, the regime where subharmonics matter. 300 screens of each kind
// give a standard error of about 2% at r = L/4 (a single screen's estimate scatters by 37%
// there). The method itself is about 2% low at small r and 5% low at L/4 with subharmonics
// (the Riemann sum of the spectrum at cell centres), 30% low at L/4 without.
TEST(PhaseScreen, StructureFunctionMatchesVonKarmanWithSubharmonics) {
  const int n = 128, n_seeds = 300;
  const double dx = 0.05, r0 = 0.15, outer = 30.0, fraction = 0.6;
  const std::vector<int> seps = {3, 6, 12, 20, 32};  // 0.15 m .. n dx / 4 = 1.6 m
  const Estimate with = measured_structure(n, dx, r0, outer, fraction, n_seeds, true, seps);
  const Estimate without = measured_structure(n, dx, r0, outer, fraction, n_seeds, false, seps);
  for (std::size_t q = 0; q < seps.size(); ++q) {
    const double r = seps[q] * dx;
    const double theory = von_karman_structure(r, r0, outer, fraction);
    const double ratio = with.mean[q] / theory;
    const double ratio_without = without.mean[q] / theory;
    std::printf("r = %4.2f m: D / theory = %.3f +- %.3f with subharmonics, %.3f +- %.3f without\n",
                r, ratio, with.std_error[q] / theory, ratio_without, without.std_error[q] / theory);
    EXPECT_NEAR(ratio, 1.0, 0.12) << "r = " << r;
    // Subharmonics only add power.
    EXPECT_GT(with.mean[q], without.mean[q]);
  }
  // At the largest separation the screen without subharmonics falls short, far beyond the
  // statistical error.
  const std::size_t last = seps.size() - 1;
  const double theory = von_karman_structure(seps[last] * dx, r0, outer, fraction);
  EXPECT_LT(without.mean[last] / theory, 0.8);
  EXPECT_GT(with.mean[last] - without.mean[last],
            5.0 * std::hypot(with.std_error[last], without.std_error[last]));
}

TEST(PhaseScreen, SampleIsBilinearAndPeriodic) {
  const PhaseScreen s = make_von_karman_screen(24, 0.3, 0.15, 30.0, 1.0, 7);
  const int n = s.n;
  const double dx = s.dx, side = n * dx;
  double scale = 0.0;
  for (double v : s.opd) scale = std::max(scale, std::abs(v));
  ASSERT_GT(scale, 0.0);
  const double tol = 1e-12 * scale;
  for (int j = 0; j < n; j += 5)
    for (int i = 0; i < n; i += 3) {
      // Node values, also one period away in any direction.
      EXPECT_NEAR(s.sample(i * dx, j * dx), s.at(i, j), tol);
      EXPECT_NEAR(s.sample(i * dx - side, j * dx + side), s.at(i, j), tol);
      EXPECT_NEAR(s.sample(i * dx - 3 * side, j * dx - 2 * side), s.at(i, j), tol);
    }
  // Inside a cell: the bilinear formula.
  const double wx = 0.3, wy = 0.8;
  const int i = 5, j = 11;
  const double expected = (1 - wy) * ((1 - wx) * s.at(i, j) + wx * s.at(i + 1, j)) +
                          wy * ((1 - wx) * s.at(i, j + 1) + wx * s.at(i + 1, j + 1));
  EXPECT_NEAR(s.sample((i + wx) * dx, (j + wy) * dx), expected, tol);
  // Across the seam: between node n - 1 and node 0, at negative and at large coordinates.
  const double across = (1 - wy) * ((1 - wx) * s.at(n - 1, n - 1) + wx * s.at(0, n - 1)) +
                        wy * ((1 - wx) * s.at(n - 1, 0) + wx * s.at(0, 0));
  EXPECT_NEAR(s.sample((wx - 1) * dx, (wy - 1) * dx), across, tol);
  EXPECT_NEAR(s.sample((n - 1 + wx) * dx, (n - 1 + wy) * dx), across, tol);
  EXPECT_NEAR(s.sample((wx - 1) * dx + 5 * side, (wy - 1) * dx - 7 * side), across, tol);
}

TEST(PhaseScreen, DeterministicPistonFreeAndScaledByFraction) {
  const PhaseScreen a = make_von_karman_screen(32, 0.1, 0.15, 30.0, 1.0, 42);
  const PhaseScreen b = make_von_karman_screen(32, 0.1, 0.15, 30.0, 1.0, 42);
  const PhaseScreen c = make_von_karman_screen(32, 0.1, 0.15, 30.0, 1.0, 43);
  const PhaseScreen q = make_von_karman_screen(32, 0.1, 0.15, 30.0, 0.25, 42);
  EXPECT_EQ(a.opd, b.opd);
  EXPECT_NE(a.opd, c.opd);
  double mean = 0.0, rms = 0.0;
  for (std::size_t k = 0; k < a.opd.size(); ++k) {
    mean += a.opd[k];
    rms += a.opd[k] * a.opd[k];
    // The OPD scales as sqrt(fraction), with the same random draws.
    EXPECT_NEAR(q.opd[k], 0.5 * a.opd[k], 1e-12 * std::abs(a.opd[k]) + 1e-20);
  }
  mean /= double(a.opd.size());
  rms = std::sqrt(rms / double(a.opd.size()));
  EXPECT_GT(rms, 1e-8);  // of order 100 nm over 3.2 m for r0 = 15 cm
  EXPECT_LT(rms, 1e-5);
  EXPECT_LT(std::abs(mean), 1e-12 * rms);
}

TEST(PhaseScreen, WithoutSubharmonicsTheScreenIsExactlyPeriodic) {
  // The seam difference s(0) - s(n-1) then has the statistics of any neighbour difference;
  // compare the mean square of the two over the edge rows of many screens.
  const int n = 32;
  double seam = 0.0, inside = 0.0;
  for (int seed = 1; seed <= 40; ++seed) {
    const PhaseScreen s = make_von_karman_screen(n, 0.1, 0.15, 30.0, 1.0, seed, false);
    for (int j = 0; j < n; ++j) {
      seam += std::pow(s.at(0, j) - s.at(n - 1, j), 2);
      inside += std::pow(s.at(n / 2, j) - s.at(n / 2 - 1, j), 2);
    }
  }
  EXPECT_NEAR(seam / inside, 1.0, 0.2);
}

}  // namespace
}  // namespace tomo::sim
