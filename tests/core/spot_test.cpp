// The elongated LGS spot and its centroid-noise covariance (core/spot.hpp): the closed-form
// limits, the geometry of the elongation, the window's truncation, and the configuration keys.
#include "core/spot.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/config.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// 700 e-, 3 e- read noise, a 1" spot on 0.25" pixels: the paper's detector, finely sampled.
SlopeNoise detector(int window, double pixel_arcsec = 0.25) {
  SlopeNoise n;
  n.photons = 700;
  n.read_noise_e = 3;
  n.spot_fwhm_rad = kArcsec;
  n.pixel_rad = pixel_arcsec * kArcsec;
  n.window_pixels = window;
  return n;
}

SlopeNoise elongated(int window, double pixel_arcsec = 0.25) {
  SlopeNoise n = detector(window, pixel_arcsec);
  n.elongation.on = true;
  return n;  // sodium at 88 km, 5 km half width, launch at the pupil's centre
}

double sigma_s() { return kArcsec / (2.0 * std::sqrt(2.0 * std::log(2.0))); }

// The read-noise variance per axis of an n x n window (docs/physics.md).
double read_variance(const SlopeNoise& n) {
  const double w = n.window_pixels;
  return n.read_noise_e * n.read_noise_e * n.pixel_rad * n.pixel_rad * w * w * (w * w - 1.0) /
         12.0 / (n.photons * n.photons);
}

TEST(Spot, RoundSpotInALargeWindowIsTheClosedForm) {
  const SlopeNoise n = detector(48);  // 12" window: the whole spot
  const SpotImage img = spot_image(n, 3.0, -2.0);
  double held = 0.0;
  for (double c : img.counts) held += c;
  EXPECT_NEAR(held, n.photons, 1e-9 * n.photons);
  const SlopeCovariance c = centroid_covariance(img);
  const double p = n.pixel_rad;
  const double expect = (sigma_s() * sigma_s() + p * p / 12.0) / n.photons + read_variance(n);
  EXPECT_NEAR(c.xx, expect, 2e-3 * expect);
  EXPECT_NEAR(c.yy, expect, 2e-3 * expect);
  EXPECT_NEAR(c.xy, 0.0, 1e-9 * expect);
  // Without read noise, the photon term alone: sigma_s^2 / N plus the pixels' p^2 / 12.
  SlopeNoise quiet = n;
  quiet.read_noise_e = 0.0;
  const SlopeCovariance q = centroid_covariance(spot_image(quiet, 0.0, 0.0));
  EXPECT_NEAR(q.xx, (sigma_s() * sigma_s() + p * p / 12.0) / n.photons, 1e-3 * q.xx);
}

TEST(Spot, ElongationGrowsWithTheDistanceToTheLaunchAlongIt) {
  const SlopeNoise n = elongated(64);  // 16": holds the longest spot of a 30 m pupil
  // rms of the truncated Gaussian of half width s: 0.5396 s; seen from b: b rms_h / h^2.
  const double rms_h = 0.53956 * n.elongation.half_width_m;
  const double h0 = n.elongation.altitude_m;
  EXPECT_EQ(spot_elongation_rad(n, 0.0, 0.0), 0.0);
  for (double b : {5.0, 10.0, 15.0}) {
    EXPECT_NEAR(spot_elongation_rad(n, b, 0.0), b * rms_h / (h0 * h0),
                1e-4 * b * rms_h / (h0 * h0));
    EXPECT_NEAR(spot_elongation_rad(n, 0.0, -b), spot_elongation_rad(n, b, 0.0), 1e-20);
  }
  const double p = n.pixel_rad, ph = n.photons, rn = read_variance(n);
  const double across = (sigma_s() * sigma_s() + p * p / 12.0) / ph + rn;
  for (double b : {5.0, 15.0}) {
    // Along x (a subaperture on the x axis): x is along the elongation, y across it.
    const SlopeCovariance c = centroid_covariance(spot_image(n, b, 0.0));
    const double e = spot_elongation_rad(n, b, 0.0);
    // The exact 1/h of the column against the linear rms: within 2%.
    EXPECT_NEAR(c.xx, across + e * e / ph, 0.02 * (c.xx - across)) << b;
    EXPECT_NEAR(c.yy, across, 2e-3 * across) << b;
    EXPECT_NEAR(c.xy, 0.0, 1e-6 * c.xx) << b;
    EXPECT_GT(c.xx - rn, 1.5 * (c.yy - rn));  // the photon noise; the read noise is round
    // At 45 degrees the same ellipse, turned: equal diagonals, and the correlation half the
    // difference of the principal variances.
    const double d = b / std::sqrt(2.0);
    const SlopeCovariance r = centroid_covariance(spot_image(n, d, d));
    EXPECT_NEAR(r.xx, r.yy, 1e-9 * r.xx);
    EXPECT_NEAR(r.xx, 0.5 * (c.xx + c.yy), 2e-3 * r.xx);
    EXPECT_NEAR(r.xy, 0.5 * (c.xx - c.yy), 5e-3 * (c.xx - c.yy));
    EXPECT_NEAR(spot_elongation_angle(n, d, d), -0.75 * kPi, 1e-12);
  }
  // A side launch: the spot next to it is round, the one across the pupil the longest.
  SlopeNoise side = n;
  side.elongation.launch_x_m = 15.0;
  EXPECT_EQ(spot_elongation_rad(side, 15.0, 0.0), 0.0);
  EXPECT_NEAR(spot_elongation_rad(side, -15.0, 0.0), spot_elongation_rad(n, 30.0, 0.0), 1e-20);
}

TEST(Spot, ASmallWindowTruncatesTheSpotAndLowersItsNoise) {
  // The window clips the long spot's wings: less light, but also less lever arm, so the
  // first-order covariance along it falls below the untruncated closed form.
  const SlopeNoise big = elongated(64), small = elongated(12);  // 16" and 3"
  const SpotImage img = spot_image(small, 15.0, 0.0);
  double held = 0.0;
  for (double c : img.counts) held += c;
  EXPECT_LT(held, 0.95 * small.photons);
  EXPECT_GT(held, kMinWindowLight * small.photons);
  SlopeNoise big_quiet = big, small_quiet = small;
  big_quiet.read_noise_e = small_quiet.read_noise_e = 0.0;
  EXPECT_LT(centroid_covariance(spot_image(small_quiet, 15.0, 0.0)).xx,
            centroid_covariance(spot_image(big_quiet, 15.0, 0.0)).xx);
}

// The configuration: keys, defaults, refusals, and the geometry's per-subaperture blocks.
const char* kLgsYaml = R"(
name: spot_test
telescope: {diameter_m: 8.0}
frame_rate_hz: 500
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30
  layers: [{altitude_m: 0, cn2_fraction: 1.0, wind_speed_ms: 5, wind_direction_deg: 0}]
wfs_defaults:
  subapertures: 8
  noise: {photons: 700, read_noise_e: 3, window_pixels: 8,
          elongation: {sodium_altitude_km: 30, sodium_half_width_km: 2, launch_x_m: 4}}
wfs:
  - {x_arcsec: 0, y_arcsec: 0, range_m: 90000}
)";

TEST(Spot, GeometryHoldsTheBlocksOfEveryValidSubaperture) {
  const SystemGeometry g = parse_config(kLgsYaml);
  const Wfs& w = g.wfs()[0];
  ASSERT_TRUE(w.elongated());
  ASSERT_EQ(int(w.noise_covariance.size()), w.n_valid());
  EXPECT_DOUBLE_EQ(w.noise.elongation.altitude_m, 30e3);
  EXPECT_DOUBLE_EQ(w.noise.elongation.half_width_m, 2e3);
  EXPECT_DOUBLE_EQ(w.noise.elongation.launch_x_m, 4.0);
  double sum = 0.0, weight = 0.0;
  for (int s = 0; s < w.n_valid(); ++s) {
    const SlopeCovariance c = w.covariance(s);
    const SlopeCovariance e = centroid_covariance(spot_image(w.noise, w.subap_x(s), w.subap_y(s)));
    EXPECT_DOUBLE_EQ(c.xx, e.xx);
    EXPECT_DOUBLE_EQ(c.xy, e.xy);
    EXPECT_DOUBLE_EQ(c.yy, e.yy);
    EXPECT_GT(c.xx * c.yy - c.xy * c.xy, 0.0);
    sum += 0.5 * (c.xx + c.yy);
    weight += 0.5 * (c.xx + c.yy) / (c.xx * c.yy - c.xy * c.xy);
  }
  EXPECT_NEAR(w.noise.sigma_rad, std::sqrt(sum / w.n_valid()), 1e-12 * w.noise.sigma_rad);
  EXPECT_NEAR(w.mean_weight(), weight / w.n_valid(), 1e-12 * w.mean_weight());
  // The subaperture farthest from the launch (x = -3.5 m) has the longest spot, along x.
  int far = 0;
  for (int s = 0; s < w.n_valid(); ++s)
    if (std::hypot(w.subap_x(s) - 4, w.subap_y(s)) > std::hypot(w.subap_x(far) - 4, w.subap_y(far)))
      far = s;
  EXPECT_GT(w.covariance(far).xx, 1.3 * w.covariance(far).yy);
  // Without elongation the same WFS is isotropic and its covariance sigma^2 I.
  const SystemGeometry iso = parse_config(kLgsYaml, {"wfs_defaults.noise={photons: 700}"});
  EXPECT_FALSE(iso.wfs()[0].elongated());
  const SlopeCovariance c0 = iso.wfs()[0].covariance(3);
  EXPECT_DOUBLE_EQ(c0.xx, iso.wfs()[0].noise.sigma_rad * iso.wfs()[0].noise.sigma_rad);
  EXPECT_EQ(c0.xy, 0.0);
  EXPECT_DOUBLE_EQ(iso.wfs()[0].mean_weight(), 1.0 / c0.xx);
}

void expect_refused(const std::vector<std::string>& overrides, const std::string& key,
                    const std::string& part) {
  try {
    (void)parse_config(kLgsYaml, overrides);
    ADD_FAILURE() << "accepted " << overrides.front();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), key) << e.what();
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST(Spot, ConfigurationRefusesWhatItCannotModel) {
  // A window that holds less than half of the longest spot names window_pixels and the spot.
  expect_refused({"wfs_defaults.noise.window_pixels=2"}, "wfs_defaults.noise.window_pixels",
                 "% of the spot of a subaperture");
  // Elongation with a given rms, on an NGS, and out-of-range values.
  expect_refused({"wfs_defaults.noise={sigma_rad: 1e-7, elongation: {}}"}, "wfs_defaults.noise",
                 "elongation given with sigma_rad");
  expect_refused({"wfs.0={x_arcsec: 0}"}, "wfs_defaults.noise.elongation", "on an NGS");
  expect_refused({"wfs_defaults.noise.elongation.sodium_half_width_km=20"},
                 "wfs_defaults.noise.elongation.sodium_half_width_km", "20");
  expect_refused({"wfs_defaults.noise.elongation.launch_x_m=300"},
                 "wfs_defaults.noise.elongation.launch_x_m", "300");
  // Every spot is imaged: a window so large that the images would take minutes is refused.
  expect_refused({"wfs_defaults.subapertures=200", "wfs_defaults.noise.window_pixels=40"},
                 "wfs_defaults.noise.window_pixels", "spot pixels per WFS");
  expect_refused({"wfs_defaults.noise.elongation.colour=1"}, "wfs_defaults.noise.elongation.colour",
                 "unknown key");
}

TEST(Spot, WrittenConfigurationKeepsTheElongation) {
  const Configuration c = parse_configuration(kLgsYaml);
  const SystemGeometry& g = c.geometry;
  const SystemGeometry back = parse_config(resolved_yaml(c));
  ASSERT_TRUE(back.wfs()[0].elongated());
  for (int s = 0; s < g.wfs()[0].n_valid(); ++s) {
    EXPECT_NEAR(back.wfs()[0].covariance(s).xx, g.wfs()[0].covariance(s).xx,
                1e-12 * g.wfs()[0].covariance(s).xx);
    EXPECT_NEAR(back.wfs()[0].covariance(s).xy, g.wfs()[0].covariance(s).xy,
                1e-12 * g.wfs()[0].covariance(s).xx);
  }
}

}  // namespace
}  // namespace tomo
