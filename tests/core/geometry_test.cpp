// Geometry: valid subapertures, grid coverage, noise model.
#include "core/geometry.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "core/config.hpp"

namespace tomo {
namespace {

TEST(Geometry, ValidSubaperturesAreSymmetricAndFillThePupilArea) {
  const SystemGeometry g = load_config("elt_8lgs_wide");
  const Wfs& w = g.wfs()[0];
  const int n = w.n_subap;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const auto v = w.valid[j * n + i];
      EXPECT_EQ(v, w.valid[j * n + (n - 1 - i)]);
      EXPECT_EQ(v, w.valid[(n - 1 - j) * n + i]);
      EXPECT_EQ(v, w.valid[i * n + j]);
    }
  // With the 0.5 threshold, the count is the pupil area in subapertures, to the edge ring.
  EXPECT_NEAR(w.n_valid(), kPi / 4 * n * n, 2.0 * n);
  // A central obstruction removes about its own area.
  const SystemGeometry o = load_config("elt_8lgs_ring300");
  const double removed = kPi / 4 * std::pow(3.6 / 0.5, 2);
  EXPECT_NEAR(w.n_valid() - o.wfs()[0].n_valid(), removed, 2.0 * 3.6 / 0.5 * kPi);
}

TEST(Geometry, ThresholdSelectsByIlluminatedFraction) {
  const Telescope t{8.0, 1.2};
  for (int j = 0; j < 10; ++j)
    for (int i = 0; i < 10; ++i) {
      const double f = illuminated_fraction(t, 10, 0.8, i, j);
      EXPECT_GE(f, 0.0);
      EXPECT_LE(f, 1.0);
    }
  EXPECT_EQ(illuminated_fraction(t, 10, 0.8, 0, 0), 0.0);  // a corner is dark
  EXPECT_EQ(illuminated_fraction(t, 10, 0.8, 2, 5), 1.0);  // inside the annulus
  // Subaperture (4, 4) has the corner at the centre: a quarter of the 0.6 m-radius obstruction
  // falls on it.
  EXPECT_NEAR(illuminated_fraction(t, 10, 0.8, 4, 4), 1.0 - kPi * 0.36 / 4 / 0.64, 0.01);
}

TEST(Geometry, GridsCoverEveryFootprintWithInterpolationSupport) {
  const SystemGeometry g = load_config("elt_8lgs_wide");
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    const double h = g.layers()[l].altitude_m;
    for (const Wfs& w : g.wfs())
      for (int k = 0; k < g.n_offsets(); ++k)
        for (double corner : {-1.0, 1.0}) {
          const double half = 0.5 * w.n_subap * w.pitch_m * w.star.cone(h);
          const double cx = h * w.star.direction.x_rad + g.layers()[l].wind_x_ms * g.offset_s(k);
          const double cy = h * w.star.direction.y_rad + g.layers()[l].wind_y_ms * g.offset_s(k);
          const double x = cx + corner * half, y = cy + corner * half;
          EXPECT_GE(x, grid.x(0) + grid.dx - 1e-9);
          EXPECT_LE(x, grid.x(grid.nx - 1) - grid.dx + 1e-9);
          EXPECT_GE(y, grid.y(0) + grid.dx - 1e-9);
          EXPECT_LE(y, grid.y(grid.ny - 1) - grid.dx + 1e-9);
        }
    EXPECT_DOUBLE_EQ(grid.dx, 0.5 * (1.0 - h / 90000.0));  // cone coordinates
  }
}

TEST(Geometry, CentroidNoiseModel) {
  const double fwhm = 1.0 * kArcsec, pix = 0.5 * kArcsec;
  // Photon noise alone: sigma_spot / sqrt(N).
  EXPECT_NEAR(centroid_noise_rad(400, 0.0, fwhm, pix, 6),
              fwhm / (2 * std::sqrt(2 * std::log(2.0))) / 20.0, 1e-15);
  // Read noise adds in quadrature and falls as 1/N.
  const double a = centroid_noise_rad(700, 3.0, fwhm, pix, 6);
  const double b = centroid_noise_rad(700, 0.0, fwhm, pix, 6);
  const double rn = 3.0 * pix * std::sqrt(36.0 * 35.0 / 12.0) / 700.0;
  EXPECT_NEAR(a * a, b * b + rn * rn, 1e-12 * a * a);
}

}  // namespace
}  // namespace tomo
