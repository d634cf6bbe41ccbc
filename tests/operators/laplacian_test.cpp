// The regulariser's Fourier symbol against the inverse von Karman spectrum it approximates.
//
// alpha^2 D^T D has the symbol alpha^2 (4 sin^2(pi f dx))^2 along x; the inverse covariance of
// the sampled layer has dx^2 / Phi(f). By construction they agree exactly (Kolmogorov part) at
// f_ref = 1/(8 dx). Elsewhere the ratio drifts as f^(1/3) (f^4 against f^(11/3)), the stencil's
// sine bends it down near Nyquist, and the outer scale flattens the spectrum at low f. Over
// the mid frequencies [1/(16 dx), 1/(4 dx)] these keep the ratio within a factor 1.5, which
// is the tolerance asserted (it is what the f^(1/3) drift alone gives over an octave and a
// half, plus a margin for the outer scale); below 1/(16 dx) the outer scale dominates.
#include <gtest/gtest.h>

#include <cmath>

#include "operators/laplacian.hpp"

namespace tomo {
namespace {

// One layer at 5 km with a grid of spacing dx and about n nodes per side: an on-axis NGS on a
// pupil of n - 3 (even) subapertures of side dx, sampled once per subaperture.
SystemGeometry one_layer(double dx, double r0, double fraction, int n) {
  GeometryConfig c;
  const int n_subap = (n - 3) / 2 * 2;
  c.telescope.diameter_m = n_subap * dx;
  c.r0_m = r0;
  c.outer_scale_m = 30.0;
  c.layers = {Layer{5000.0, fraction, 0.0, 0.0}};
  WfsConfig w;
  w.n_subap = n_subap;
  w.pitch_m = dx;
  w.noise.sigma_rad = 1e-7;
  c.wfs = {w};
  SystemGeometry g(c);
  EXPECT_DOUBLE_EQ(g.grids()[0].dx, dx);
  EXPECT_GE(g.grids()[0].nx, n - 1);
  return g;
}

// The symbol of L^T L measured on a plane wave cos(2 pi f x), away from the grid's edges.
double measured_symbol(const SystemGeometry& g, double f) {
  const Grid& grid = g.grids()[0];
  const Laplacian<double> lap(g);
  Vec<double> x(grid.size()), lx(grid.size()), llx(grid.size());
  for (int j = 0; j < grid.ny; ++j)
    for (int i = 0; i < grid.nx; ++i) x[j * grid.nx + i] = std::cos(2 * kPi * f * grid.x(i));
  lap.apply(x, lx);
  lap.apply(lx, llx);
  double worst = 0.0, symbol = 0.0;
  int count = 0;
  for (int j = 3; j < grid.ny - 3; ++j)
    for (int i = 3; i < grid.nx - 3; ++i) {
      const Index k = j * grid.nx + i;
      if (std::abs(x[k]) < 0.5) continue;
      const double s = llx[k] / x[k];
      if (count++ == 0) symbol = s;
      worst = std::max(worst, std::abs(s - symbol) / symbol);
    }
  EXPECT_LT(worst, 1e-9) << "not a convolution in the interior";
  return symbol;
}

TEST(Laplacian, SymbolMatchesInverseVonKarmanAtTheReferenceFrequency) {
  for (double dx : {0.25, 0.5, 1.0}) {
    const SystemGeometry g = one_layer(dx, 0.156, 0.3, 64);
    const double f = laplacian_reference_frequency(dx);
    const double kolmogorov = von_karman_psd(f, 0.156, kInfinity, 0.3);
    EXPECT_NEAR(measured_symbol(g, f) / (dx * dx / kolmogorov), 1.0, 1e-9) << "dx " << dx;
  }
}

TEST(Laplacian, SymbolTracksInverseVonKarmanOverMidFrequencies) {
  const double dx = 0.5;
  const int n = 64;
  const SystemGeometry g = one_layer(dx, 0.156, 0.6, n);
  for (int m = n / 16; m <= n / 4; ++m) {
    const double f = m / (n * dx);
    const double target = dx * dx / von_karman_psd(f, 0.156, 30.0, 0.6);
    const double ratio = measured_symbol(g, f) / target;
    EXPECT_GT(ratio, 1.0 / 1.5) << "f = " << f;
    EXPECT_LT(ratio, 1.5) << "f = " << f;
  }
}

TEST(Laplacian, ScaleFollowsR0FractionAndSpacing) {
  // alpha ~ r0^(5/6) fraction^(-1/2) dx^(-5/6) (Ellerbroek's scaling).
  const double a = laplacian_scale(0.15, 0.5, 0.5);
  EXPECT_NEAR(laplacian_scale(0.30, 0.5, 0.5) / a, std::pow(2.0, 5.0 / 6.0), 1e-12);
  EXPECT_NEAR(laplacian_scale(0.15, 0.125, 0.5) / a, 2.0, 1e-12);
  EXPECT_NEAR(laplacian_scale(0.15, 0.5, 0.25) / a, std::pow(2.0, 5.0 / 6.0), 1e-12);
}

TEST(Laplacian, PistonIsInTheNullSpace) {
  const SystemGeometry g = one_layer(0.5, 0.156, 1.0, 9);
  const Laplacian<double> lap(g);
  const Vec<double> ones = Vec<double>::Ones(g.grids()[0].size());
  Vec<double> out(ones.size());
  lap.apply(ones, out);
  EXPECT_LT(out.lpNorm<Eigen::Infinity>(), 1e-12 * lap.alpha(0));
}

}  // namespace
}  // namespace tomo
