// SLODAR: single layers found at their altitude, the RAVEN profile recovered from simulated
// telemetry, the non-negative least squares, the move onto other altitudes, and the refusals.
#include "tools/slodar/slodar.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"

namespace tomo::slodar {
namespace {

// Frames of `realisations` independent atmospheres (seeds 1000 r + 1) into s.
void feed(Slodar& s, const SystemGeometry& g, const AtmosphereConfig& atm, int frames,
          int realisations, bool noise) {
  sim::ScreenOptions so;
  so.duration_s = frames / g.frame_rate_hz();
  Eigen::VectorXd slopes(g.n_slopes());
  for (int r = 0; r < realisations; ++r) {
    const sim::FrozenFlowAtmosphere a(atm, g, 1000 * std::uint64_t(r) + 1, so);
    const sim::ShTelemetry wfs(g, a, 2, 1000 * std::uint64_t(r) + 2, noise);
    s.restart();
    for (int k = 0; k < frames; ++k) {
      wfs.frame(wfs.frame_time(k), slopes);
      s.add(slopes);
    }
  }
}

// RAVEN: 3 NGS on a 60" ring (pairs 104" apart: offset 1 of its 0.8 m subapertures is
// 1588 m), one LGS at 90 km.
TEST(Slodar, PairsOfOneRangeAreUsedAndTheLgsWithAnNgsIsNot) {
  const Configuration c = load_configuration("raven");
  const Slodar s(c.geometry);
  int cross = 0, autos = 0;
  for (const Pair& p : s.pairs()) {
    if (p.a != p.b && p.b == 3) {
      EXPECT_FALSE(p.used);
      EXPECT_NE(p.why_not.find("ranges"), std::string::npos) << p.why_not;
      continue;
    }
    EXPECT_TRUE(p.used) << p.a << " " << p.b << ": " << p.why_not;
    if (p.a == p.b) {
      ++autos;
      continue;
    }
    ++cross;
    EXPECT_NEAR(p.baseline_rad, 60.0 * std::sqrt(3.0) * kArcsec, 1e-9);
    EXPECT_NEAR(p.resolution_m, 0.8 / p.baseline_rad, 1e-6);
    EXPECT_NEAR(p.max_altitude_m, 9 * p.resolution_m, 1e-6);
  }
  EXPECT_EQ(cross, 3);
  EXPECT_EQ(autos, 4);
  // The automatic grid: offsets 0 to 9 of the pairs.
  ASSERT_EQ(s.altitudes_m().size(), 10u);
  EXPECT_NEAR(s.altitudes_m()[9], 9 * 0.8 / (60.0 * std::sqrt(3.0) * kArcsec), 1e-6);
}

// The impulse response of a layer seen by two NGS peaks where their footprints coincide:
// offset -h dtheta / d, at the grid's offset nearest to it (this pair's baseline is 30 deg
// off the grid's axes).
TEST(Slodar, TheImpulseResponsePeaksWhereTheFootprintsCoincide) {
  const Configuration c = load_configuration("raven");
  const Slodar s(c.geometry);
  const Pair& p = s.pairs()[1];  // WFS 0 and 1
  ASSERT_TRUE(p.used);
  const Wfs &a = c.geometry.wfs()[0], &b = c.geometry.wfs()[1];
  const double tx = b.star.direction.x_rad - a.star.direction.x_rad;
  const double ty = b.star.direction.y_rad - a.star.direction.y_rad;
  for (int k = 0; k <= 6; ++k) {
    const double h = k * p.resolution_m;
    const double dx = -h * tx / 0.8, dy = -h * ty / 0.8;
    double best = -1, at_x = 99, at_y = 99;
    for (int j = -9; j <= 9; ++j)
      for (int i = -9; i <= 9; ++i) {
        const double r = s.response(1, 0, i, j, h) + s.response(1, 1, i, j, h);
        if (r > best) best = r, at_x = i, at_y = j;
      }
    EXPECT_LE(std::hypot(at_x - dx, at_y - dy), 0.75) << k;
  }
}

// One layer at an altitude of the grid, noise-free telemetry: 80% of it there and 97% within
// one bin (the method's resolution), r0 within 10% (4 realisations of 3000 frames, 12 s each:
// the covariances' large scales converge slowly).
TEST(Slodar, FindsASingleLayerAtItsAltitude) {
  const Configuration c = load_configuration("raven");
  const Slodar probe(c.geometry);
  for (int k : {0, 4}) {
    AtmosphereConfig atm = c.atmosphere;
    atm.layers = {{probe.altitudes_m()[std::size_t(k)], 1.0, 12.0, 4.0}};
    Slodar s(c.geometry);
    feed(s, c.geometry, atm, 3000, 4, false);
    const Profile p = s.estimate();
    const std::size_t at = std::size_t(k);
    EXPECT_GT(p.fraction[at], 0.8) << k;
    double near = 0;
    for (std::size_t i = at == 0 ? 0 : at - 1; i <= at + 1; ++i) near += p.fraction[i];
    EXPECT_GT(near, 0.97) << k;
    EXPECT_NEAR(p.r0_m, atm.r0_m, 0.1 * atm.r0_m) << k;
    EXPECT_LT(p.relative_residual, 0.2) << k;
  }
}

// The RAVEN profile (the paper's Table: 0.596, 0.224, 0.180 at 0, 5.5 and 10.5 km, r0
// 0.156 m), with the slope noise, fitted at the reconstruction layers: fractions within 0.05
// and r0 within 10% from 4 realisations of 4000 frames (16 s each at 250 Hz); and the winds
// of the temporal cross-covariances at 40, 100 and 200 ms within 2 m/s (the paper's figure
// for its estimates on RAVEN).
TEST(Slodar, RecoversTheRavenProfileAndWindsWithNoise) {
  const Configuration c = load_configuration("raven");
  Options o;
  o.delays_frames = {10, 25, 50};
  Slodar s(c.geometry, o);
  feed(s, c.geometry, c.atmosphere, 4000, 4, true);
  std::vector<double> layers;
  for (const Layer& l : c.geometry.layers()) layers.push_back(l.altitude_m);
  const Profile p = s.estimate(layers);
  ASSERT_EQ(p.altitude_m, layers);
  for (std::size_t l = 0; l < layers.size(); ++l)
    EXPECT_NEAR(p.fraction[l], c.atmosphere.layers[l].cn2_fraction, 0.05) << layers[l];
  EXPECT_NEAR(p.r0_m, 0.156, 0.0156);
  // The Cn2 dh of the whole atmosphere: r0^(-5/3) / (0.423 k^2), 33.1e-14 m^(1/3) at 0.156 m.
  double cn2 = 0;
  for (double v : p.cn2_dh_m13) cn2 += v;
  const double k = 2 * kPi / 500e-9;
  EXPECT_NEAR(cn2, std::pow(p.r0_m, -5.0 / 3.0) / (0.423 * k * k), 1e-20);
  // On the automatic grid, the profile's fractions sum to 1 and the total is the same r0
  // within 5%.
  const Profile q = s.estimate();
  double sum = 0;
  for (double f : q.fraction) sum += f;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_NEAR(q.r0_m, p.r0_m, 0.05 * p.r0_m);
  const std::vector<CrossCorrelationWind> w = cross_correlation_winds(s, layers, 250.0);
  ASSERT_EQ(w.size(), layers.size());
  for (std::size_t l = 0; l < layers.size(); ++l) {
    const Layer& truth = c.atmosphere.layers[l];
    EXPECT_EQ(w[l].altitude_m, layers[l]);
    EXPECT_TRUE(w[l].reliable) << layers[l];
    EXPECT_LT(std::hypot(w[l].vx_ms - truth.wind_x_ms, w[l].vy_ms - truth.wind_y_ms), 2.0)
        << layers[l] << ": " << w[l].vx_ms << ", " << w[l].vy_ms;
  }
  // What update_profile takes.
  ReconstructorOptions ro;
  ro.iterations = 1;
  Reconstructor<float> rec(c.geometry, ro);
  EXPECT_NO_THROW(rec.update_profile(p.fraction));
}

// Lawson-Hanson: the KKT conditions (x >= 0; the gradient zero where x > 0 and pointing
// outwards where x = 0) on random problems, and an exact non-negative solution recovered.
TEST(Nnls, MeetsTheOptimalityConditions) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01;
  for (int trial = 0; trial < 20; ++trial) {
    const int rows = 40, cols = 12;
    Eigen::MatrixXd a(rows, cols);
    for (Index i = 0; i < a.size(); ++i) a.data()[i] = n01(rng);
    Eigen::VectorXd y(rows);
    for (Index i = 0; i < rows; ++i) y[i] = n01(rng);
    const Eigen::MatrixXd m = a.transpose() * a;
    const Eigen::VectorXd v = a.transpose() * y;
    const Eigen::VectorXd x = nnls(m, v);
    const Eigen::VectorXd w = v - m * x;
    for (Index i = 0; i < cols; ++i) {
      EXPECT_GE(x[i], 0.0);
      if (x[i] > 0)
        EXPECT_NEAR(w[i], 0.0, 1e-8) << trial << " " << i;
      else
        EXPECT_LE(w[i], 1e-8) << trial << " " << i;
    }
    // An exact non-negative solution, some of it 0.
    Eigen::VectorXd truth(cols);
    for (Index i = 0; i < cols; ++i) truth[i] = i % 3 == 0 ? 0.0 : std::abs(n01(rng));
    EXPECT_LT((nnls(m, m * truth) - truth).norm(), 1e-8 * truth.norm()) << trial;
    // At the scale of slope covariances (1e-13 rad^2 and below): the same solution.
    const double c2 = 1e-26;
    EXPECT_LT((nnls(c2 * m, c2 * v) - x).norm(), 1e-8 * (1 + x.norm())) << trial;
  }
  EXPECT_THROW((void)nnls(Eigen::MatrixXd(2, 3), Eigen::VectorXd(2)), std::invalid_argument);
}

TEST(MapToLayers, SharesEachAltitudeLinearlyBetweenItsNeighbours) {
  // Layers out of order, as a configuration may give them.
  const std::vector<double> layers = {10000, 0, 4000};
  const auto f = map_to_layers({0, 2000, 4000, 7000, 12000}, {0.2, 0.2, 0.2, 0.2, 0.2}, layers);
  EXPECT_NEAR(f[1], 0.2 + 0.1, 1e-12);        // 0 km, half of 2 km
  EXPECT_NEAR(f[2], 0.1 + 0.2 + 0.1, 1e-12);  // 4 km, half of 2 km and of 7 km
  EXPECT_NEAR(f[0], 0.1 + 0.2, 1e-12);        // 10 km, half of 7 km and all of 12 km
  EXPECT_THROW((void)map_to_layers({0}, {1, 2}, layers), std::invalid_argument);
  EXPECT_THROW((void)map_to_layers({0}, {1}, {}), std::invalid_argument);
}

TEST(Slodar, RefusesBadInputAndChangesNothing) {
  const Configuration c = load_configuration("raven");
  Slodar s(c.geometry);
  EXPECT_THROW((void)s.estimate(), std::logic_error);
  Eigen::VectorXd frame = Eigen::VectorXd::Zero(c.geometry.n_slopes());
  EXPECT_THROW(s.add(Eigen::VectorXd::Zero(3)), std::invalid_argument);
  frame[17] = std::numeric_limits<double>::quiet_NaN();
  try {
    s.add(frame);
    ADD_FAILURE() << "a NaN slope was taken";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("slope 17"), std::string::npos) << e.what();
  }
  EXPECT_EQ(s.frames(), 0);
  // Options out of range, named.
  auto refused = [&](Options o, const std::string& key) {
    try {
      Slodar bad(c.geometry, o);
      ADD_FAILURE() << key;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  Options o;
  o.altitudes_m = {0, 5000, 4000};
  refused(o, "altitudes_m[2]");
  o = {};
  o.max_altitude_m = -1;
  refused(o, "max_altitude_m");
  o = {};
  o.edge_points = 0;
  refused(o, "edge_points");
  o = {};
  o.min_pairs = 1000;
  refused(o, "min_pairs");
  o = {};
  o.delays_frames = {5, 5};
  refused(o, "delays_frames[1]");
  // A geometry with no usable pair: one WFS.
  const SystemGeometry one = load_config("raven", {"wfs=[{x_arcsec: 0, y_arcsec: 0}]"});
  try {
    Slodar none(one);
    ADD_FAILURE() << "one WFS";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("no pair of WFS"), std::string::npos) << e.what();
  }
  // The fit at altitudes beyond the theory's table.
  frame.setRandom();
  s.add(frame);
  s.add(-frame);
  EXPECT_THROW((void)s.estimate({0, 50000}), std::invalid_argument);
  // Winds need delays.
  EXPECT_THROW((void)cross_correlation_winds(s, {0}, 250.0), std::logic_error);
}

// A delayed pair never reaches back across restart(): two sequences of 3 frames with a delay
// of 2 frames give 1 + 1 pairs, and a sequence shorter than the delay none.
TEST(Slodar, DelayedPairsStayInsideASequence) {
  const Configuration c = load_configuration("raven");
  Options o;
  o.delays_frames = {2};
  o.remove_mean = false;
  Slodar s(c.geometry, o);
  const Eigen::VectorXd a = Eigen::VectorXd::Random(c.geometry.n_slopes());
  s.add(a);
  EXPECT_THROW((void)s.measured(1, 0, 0, 0, 1), std::logic_error);  // no pair 2 apart yet
  s.add(a);
  s.add(a);
  const double one = s.measured(1, 0, 0, 0, 1);  // frames 0 and 2: the same slopes
  EXPECT_NEAR(one, s.measured(1, 0, 0, 0, 0), 1e-12 * std::abs(one));
  s.restart();
  s.add(-a);
  s.add(-a);
  s.add(-a);  // its pair 2 apart is (-a, -a), not (a, -a): the product's sign is kept
  EXPECT_NEAR(s.measured(1, 0, 0, 0, 1), one, 1e-12 * std::abs(one));
}

TEST(Slodar, AddAllocatesNothing) {
  const Configuration c = load_configuration("raven");
  Slodar s(c.geometry);
  const Eigen::VectorXd frame = Eigen::VectorXd::Random(c.geometry.n_slopes());
  s.add(frame);
  const std::size_t before = allocation_count();
  for (int k = 0; k < 10; ++k) s.add(frame);
  EXPECT_EQ(allocation_count() - before, 0u);
  EXPECT_EQ(s.frames(), 11);
}

}  // namespace
}  // namespace tomo::slodar
