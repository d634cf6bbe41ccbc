// The end-to-end MOAO simulation: the Strehl ratio and the DM-surface residual against exact
// values, and the simulation against physical limits (a longer loop delay and a wrong wind
// model lower the Strehl; the truth and the single time-step reconstructor do not depend on
// the multi one's model).
#include "tools/moao/moao.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "core/config.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo::moao {
namespace {

TEST(Strehl, IsOneForAFlatOrPistonResidual) {
  EXPECT_EQ(strehl(Eigen::VectorXd::Zero(50), 1.65e-6), 1.0);
  EXPECT_NEAR(strehl(Eigen::VectorXd::Constant(50, 3.1e-7), 1.65e-6), 1.0, 1e-12);
}

TEST(Strehl, IsTheSquaredCosineOfATwoLevelResidual) {
  // Half the pupil at +a, half at -a: <exp(i k r)> = cos(k a).
  const double lambda = 1.65e-6, a = 0.11e-6;
  Eigen::VectorXd r(40);
  for (Index i = 0; i < r.size(); ++i) r[i] = (i % 2 == 0 ? a : -a) + 2e-7;
  const double c = std::cos(2 * kPi * a / lambda);
  EXPECT_NEAR(strehl(r, lambda), c * c, 1e-12);
  EXPECT_NEAR(rms_nm(r), a * 1e9, 1e-6);
}

TEST(Strehl, FollowsMarechalForSmallResiduals) {
  // A smooth residual of 0.1 rad rms: S = exp(-sigma^2) to O(sigma^4).
  const double lambda = 1e-6;
  Eigen::VectorXd r(1000);
  for (Index i = 0; i < r.size(); ++i)
    r[i] = std::sin(0.37 * double(i)) * 1e-6 / (2 * kPi) * 0.1 * std::sqrt(2.0);
  const double sigma = rms_nm(r) * 1e-9 * 2 * kPi / lambda;
  EXPECT_NEAR(sigma, 0.1, 2e-3);
  EXPECT_NEAR(strehl(r, lambda), std::exp(-sigma * sigma), 1e-4);
}

Grid square_nodes(int n, double dx) {
  Grid g;
  g.nx = g.ny = n;
  g.dx = dx;
  g.x0 = g.y0 = -0.5 * (n - 1) * dx;
  return g;
}

// Samples f on every point of `grid`, row-major.
template <class F>
Eigen::VectorXd sample(const Grid& grid, F f) {
  Eigen::VectorXd v(grid.size());
  for (int j = 0; j < grid.ny; ++j)
    for (int i = 0; i < grid.nx; ++i) v[Index(j) * grid.nx + i] = f(grid.x(i), grid.y(j));
  return v;
}

TEST(FinePupil, InterpolatesBilinearSurfacesExactly) {
  const Telescope tel{4.0, 0.8};
  const Grid nodes = square_nodes(9, 0.5);
  auto f = [](double x, double y) { return 1e-7 * (1 + 3 * x - 2 * y + 0.7 * x * y); };
  for (int sampling : {1, 2, 3, 5}) {
    const FinePupil pupil(tel, nodes, sampling);
    EXPECT_EQ(pupil.grid().nx, 8 * sampling + 1);
    EXPECT_DOUBLE_EQ(pupil.grid().dx, 0.5 / sampling);
    Eigen::VectorXd r;
    pupil.residual(sample(pupil.grid(), f), sample(nodes, f), r);
    ASSERT_EQ(r.size(), pupil.n_points());
    EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-20) << "sampling " << sampling;
  }
}

TEST(FinePupil, KeepsTheAnnulusOnly) {
  const Telescope tel{4.0, 1.0};
  const Grid nodes = square_nodes(9, 0.5);
  const FinePupil pupil(tel, nodes, 4);
  Index inside = 0;
  for (int j = 0; j < pupil.grid().ny; ++j)
    for (int i = 0; i < pupil.grid().nx; ++i) {
      const double r = std::hypot(pupil.grid().x(i), pupil.grid().y(j));
      inside += (r <= 2.0 && r >= 0.5) ? 1 : 0;
    }
  EXPECT_EQ(pupil.n_points(), inside);
}

TEST(FinePupil, SeesTheFittingErrorBetweenActuators) {
  // A curved surface: exact at the nodes, not between them.
  const Telescope tel{4.0, 0.0};
  const Grid nodes = square_nodes(9, 0.5);
  auto f = [](double x, double y) { return 1e-7 * (x * x + y * y); };
  Eigen::VectorXd r1, r2;
  const FinePupil at_nodes(tel, nodes, 1), fine(tel, nodes, 2);
  at_nodes.residual(sample(at_nodes.grid(), f), sample(nodes, f), r1);
  fine.residual(sample(fine.grid(), f), sample(nodes, f), r2);
  EXPECT_LT(r1.cwiseAbs().maxCoeff(), 1e-20);
  // At a cell's centre, bilinear overestimates x^2 + y^2 by 2 (dx/2)^2 = 2 x 0.0625.
  EXPECT_NEAR(r2.cwiseAbs().maxCoeff(), 1e-7 * 2 * 0.0625, 1e-12);
  EXPECT_GT(rms_nm(r2), 1.0);
}

TEST(ModelWind, IsAlongAndAcrossEachLayersWind) {
  std::vector<Layer> l(2);
  l[0].wind_x_ms = 3;
  l[0].wind_y_ms = 4;
  const auto along = wind_with_error(l, 5, 0), across = wind_with_error(l, 0, 5);
  EXPECT_NEAR(along[0].wind_x_ms, 6, 1e-12);
  EXPECT_NEAR(along[0].wind_y_ms, 8, 1e-12);
  EXPECT_NEAR(across[0].wind_x_ms, -1, 1e-12);
  EXPECT_NEAR(across[0].wind_y_ms, 7, 1e-12);
  // No wind: +x is its direction.
  EXPECT_NEAR(along[1].wind_x_ms, 5, 1e-12);
  EXPECT_NEAR(across[1].wind_y_ms, 5, 1e-12);
}

// The test geometry with a few science directions inside the guide-star field.
SystemGeometry field_geometry() {
  GeometryConfig c = test::small_geometry().config();
  c.science = {{}, {10 * kArcsec, 0}, {0, -15 * kArcsec}};
  return SystemGeometry(c);
}

Options quick() {
  Options o;
  o.frames = 30;
  o.burn_in = 20;
  o.threads = 2;
  o.noise = false;
  return o;
}

double mean_strehl(const Result& r, bool multi) {
  double s = 0;
  for (const DirectionResult& d : r.directions) s += multi ? d.strehl_multi : d.strehl_single;
  return s / double(r.directions.size());
}

double mean_strehl_check(const Result& r, bool multi) {
  double s = 0;
  for (const DirectionResult& d : r.directions)
    s += multi ? d.strehl_check_multi : d.strehl_check_single;
  return s / double(r.directions.size());
}

TEST(Simulate, BoxStrehlIsTheExactOneOverTheWholePsfAndHigherInASmallerBox) {
  // The paper's Strehl: the PSF's peak over its light in a box, against the perfect PSF's.
  // Over the whole PSF both hold the same light (Parseval: |exp(i phi)| = 1 on the pupil), so
  // it is the exact Strehl; a smaller box drops more of the corrected PSF's halo than of the
  // perfect one, so it raises it.
  const SystemGeometry g = test::small_geometry();
  Options o = quick();
  o.strehl_box_rad = 3600 * kArcsec;  // beyond the PSF's field: the whole PSF
  o.ee_box_rad = 3600 * kArcsec;
  const Result whole = simulate(g, test::atmosphere_of(g), o);
  EXPECT_EQ(whole.ee_box_rad, whole.strehl_box_rad);
  EXPECT_TRUE(whole.images.psf.empty());  // the PSFs are kept only with Options::images
  EXPECT_TRUE(whole.images.residual.empty());
  EXPECT_GT(whole.strehl_box_rad, 0.0);
  EXPECT_LT(whole.strehl_box_rad, 3600 * kArcsec);  // clipped to the PSF's field
  o.strehl_box_rad = o.ee_box_rad = 0.25 * whole.strehl_box_rad;
  const Result quarter = simulate(g, test::atmosphere_of(g), o);
  EXPECT_NEAR(quarter.strehl_box_rad, 0.25 * whole.strehl_box_rad, whole.strehl_box_rad / 20);
  ASSERT_EQ(whole.directions.size(), quarter.directions.size());
  for (std::size_t d = 0; d < whole.directions.size(); ++d) {
    const DirectionResult& w = whole.directions[d];
    EXPECT_NEAR(w.strehl_box_single, w.strehl_single, 1e-9 * w.strehl_single) << d;
    EXPECT_NEAR(w.strehl_box_multi, w.strehl_multi, 1e-9 * w.strehl_multi) << d;
    EXPECT_GT(quarter.directions[d].strehl_box_single, w.strehl_single) << d;
    EXPECT_GT(quarter.directions[d].strehl_box_multi, w.strehl_multi) << d;
    EXPECT_EQ(quarter.directions[d].strehl_single, w.strehl_single) << d;  // unchanged
    // The ensquared energy: all of the light in the whole PSF, part of it in the quarter box,
    // and at least the Strehl's share of the perfect PSF's light in that box.
    EXPECT_NEAR(w.ee_single, 1.0, 1e-12) << d;
    EXPECT_NEAR(w.ee_multi, 1.0, 1e-12) << d;
    EXPECT_GT(quarter.directions[d].ee_single, 0.0) << d;
    EXPECT_LT(quarter.directions[d].ee_single, 1.0) << d;
  }
  // Without a box, none.
  EXPECT_EQ(simulate(g, test::atmosphere_of(g), quick()).directions[0].strehl_box_single, 0.0);
}

TEST(Simulate, ALongerLoopDelayLowersTheStrehl) {
  const SystemGeometry g = field_geometry();
  Options o = quick();
  o.lag_frames = 0;
  const Result now = simulate(g, test::atmosphere_of(g), o);
  o.lag_frames = 4;
  const Result late = simulate(g, test::atmosphere_of(g), o);
  ASSERT_EQ(now.directions.size(), 3u);
  for (const DirectionResult& d : now.directions) {
    EXPECT_GT(d.strehl_single, 0.0);
    EXPECT_LE(d.strehl_single, 1.0);
  }
  EXPECT_GT(mean_strehl(now, false), mean_strehl(late, false) + 0.02);
  EXPECT_GT(mean_strehl(now, true), mean_strehl(late, true) + 0.02);
}

TEST(Simulate, AWrongWindModelLowersTheMultiStrehlOnly) {
  // Without a loop delay, and near convergence: a model wind faster than the truth partly
  // predicts the turbulence, which makes up for a loop delay (the DM meets the turbulence of
  // a later frame) and for the lag of a warm-started solver that is not converged (its
  // estimate trails the turbulence), so that there the best model wind is not the true one.
  // The paper's tolerance to wind errors is asymmetric in the same sense.
  const SystemGeometry g = field_geometry();
  Options o = quick();
  o.frames = 100;
  o.iterations = 20;
  o.lag_frames = 0;
  const Result right = simulate(g, test::atmosphere_of(g), o);
  for (auto [along, across] :
       {std::pair{-15.0, 0.0}, std::pair{15.0, 0.0}, std::pair{0.0, -15.0}, std::pair{0.0, 15.0}}) {
    o.wind_error_parallel_ms = along;
    o.wind_error_perpendicular_ms = across;
    const Result wrong = simulate(g, test::atmosphere_of(g), o);
    EXPECT_LT(mean_strehl(wrong, true), mean_strehl(right, true) - 0.005)
        << along << ", " << across << " m/s: " << mean_strehl(wrong, true) << " against "
        << mean_strehl(right, true);
    EXPECT_EQ(wrong.frames_not_ok_single + wrong.frames_not_ok_multi, 0);
    for (std::size_t d = 0; d < right.directions.size(); ++d)
      EXPECT_EQ(right.directions[d].strehl_single, wrong.directions[d].strehl_single);
  }
  EXPECT_EQ(right.multi_offsets_frames, (std::vector<int>{0, 3}));
}

// 8 m, 8 x 8 subapertures, 3 NGS on a 40 arcsec ring, two equally fast layers (so that one
// parallel error reverses both winds), a grid of two points per subaperture (at one point per
// subaperture, the bilinear shift of the layers by v dt is too coarse a model of the past
// frames, and the multi time-step reconstructor loses: docs/moao.md).
const char* kGainCase = R"(
name: moao_gain
telescope: {diameter_m: 8.0, central_obstruction_m: 0.0}
frame_rate_hz: 200
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0,     cn2_fraction: 0.5, wind_speed_ms: 15.0, wind_direction_deg: 30}
    - {altitude_m: 10000, cn2_fraction: 0.5, wind_speed_ms: 15.0, wind_direction_deg: 160}
wfs_defaults:
  subapertures: 8
  noise: {sigma_rad: 1.0e-7}
wfs:
  - ring: {count: 3, radius_arcsec: 40, angle0_deg: 90}
science:
  - {x_arcsec: 0, y_arcsec: 0}
  - {ring: {count: 6, radius_arcsec: 40, angle0_deg: 0}}
time_offsets: {dt_s: [0.05]}
reconstruction: {oversampling: 2}
)";

TEST(Simulate, TheMultiTimeStepGainsWithTheTrueWindsAndLosesWithReversedOnes) {
  // End to end, this is the frozen-flow sign convention of the whole chain: the simulated
  // atmosphere, the past frames' shifts in the reconstructor's model and the DM's delay.
  const SystemGeometry g = parse_config(kGainCase);
  Options o = quick();
  o.frames = 60;
  o.burn_in = 60;
  const Result right = simulate(g, test::atmosphere_of(g), o);
  EXPECT_GT(mean_strehl(right, true), 1.1 * mean_strehl(right, false));  // 0.65 against 0.54
  o.wind_error_parallel_ms = -30;  // -v: every layer's model wind reversed
  const Result reversed = simulate(g, test::atmosphere_of(g), o);
  EXPECT_LT(mean_strehl(reversed, true), 0.5 * mean_strehl(reversed, false));  // 0.03
}

TEST(Simulate, TheOnLineModelFindsTheWindsAndKeepsTheGain) {
  // The third reconstructor starts with no wind; the estimator thread's windows of 0.5 s
  // (100 frames) give it the winds through update_wind, and the run waits for each window,
  // so it is deterministic.
  const SystemGeometry g = parse_config(kGainCase);
  Options o = quick();
  o.frames = 60;
  o.burn_in = 300;
  o.online = true;
  o.online_estimator.window_s = 0.5;
  o.online_estimator.delays_s = {0.02, 0.05, 0.1};
  const Result r = simulate(g, test::atmosphere_of(g), o);
  const OnlineResult& on = r.online;
  EXPECT_EQ(on.windows, 3u);
  EXPECT_EQ(on.window_end_frames, (std::vector<int>{99, 199, 299}));
  EXPECT_GE(on.applied, 1u);
  EXPECT_EQ(on.dropped, 0u);
  EXPECT_EQ(on.frames_not_ok, 0);
  EXPECT_TRUE(on.error.empty()) << on.error;
  ASSERT_EQ(on.wind_x_ms.size(), 2u);
  for (int l = 0; l < 2; ++l) {
    const Layer& truth = g.layers()[std::size_t(l)];
    EXPECT_NEAR(on.wind_x_ms[std::size_t(l)], truth.wind_x_ms, 2.0) << "layer " << l;
    EXPECT_NEAR(on.wind_y_ms[std::size_t(l)], truth.wind_y_ms, 2.0) << "layer " << l;
  }
  double online = 0;
  for (const DirectionResult& d : r.directions) online += d.strehl_online;
  online /= double(r.directions.size());
  // The gain of the true model, nearly all of it (0.65 against 0.54 single, above).
  EXPECT_GT(online, 1.1 * mean_strehl(r, false));
  EXPECT_NEAR(online, mean_strehl(r, true), 0.03);
  // The same run again: the same frames get the same updates.
  const Result again = simulate(g, test::atmosphere_of(g), o);
  for (std::size_t d = 0; d < r.directions.size(); ++d)
    EXPECT_EQ(again.directions[d].strehl_online, r.directions[d].strehl_online);
}

TEST(Simulate, ACheckPairWithTheMainPairsSettingsIsTheMainPairBitForBit) {
  const SystemGeometry g = field_geometry();
  Options o = quick();
  o.check_burn_in = o.burn_in;
  o.check_iterations = o.iterations;
  const Result r = simulate(g, test::atmosphere_of(g), o);
  EXPECT_EQ(r.frames_not_ok_check, 0);
  for (const DirectionResult& d : r.directions) {
    EXPECT_GT(d.strehl_single, 0.0);
    EXPECT_EQ(d.strehl_check_single, d.strehl_single);
    EXPECT_EQ(d.strehl_check_multi, d.strehl_multi);
  }
  // Without a check, none.
  EXPECT_EQ(simulate(g, test::atmosphere_of(g), quick()).directions[0].strehl_check_single, 0.0);
}

TEST(Simulate, ACheckPairAtOtherIterationsIsTheMainPairOfARunAtThem) {
  const SystemGeometry g = field_geometry();
  Options o = quick();
  o.check_iterations = 1;
  const Result r = simulate(g, test::atmosphere_of(g), o);
  o = quick();
  o.iterations = 1;
  const Result one = simulate(g, test::atmosphere_of(g), o);
  for (std::size_t d = 0; d < r.directions.size(); ++d) {
    EXPECT_EQ(r.directions[d].strehl_check_single, one.directions[d].strehl_single);
    EXPECT_EQ(r.directions[d].strehl_check_multi, one.directions[d].strehl_multi);
    EXPECT_NE(r.directions[d].strehl_check_single, r.directions[d].strehl_single);
  }
}

TEST(Simulate, ACheckPairStartedColdAtTheWindowCarriesItsTransient) {
  // Started at the first evaluated frame, the check pair's first frames are those of a cold
  // solver at one iteration per frame: both its Strehls are below the main pair's, on the same
  // frames. (At 4 iterations the small system converges within the first frame, and the
  // multi time-step pair, whose past beams join as its history fills, ends no lower.)
  const SystemGeometry g = field_geometry();
  Options o = quick();
  o.check_burn_in = 0;
  o.frames = 10;
  o.iterations = 1;
  const Result r = simulate(g, test::atmosphere_of(g), o);
  EXPECT_LT(mean_strehl_check(r, false), mean_strehl(r, false));
  EXPECT_LT(mean_strehl_check(r, true), mean_strehl(r, true));
  // Started with a burn-in of its own, it comes nearer.
  o.check_burn_in = o.burn_in / 2;
  const Result later = simulate(g, test::atmosphere_of(g), o);
  EXPECT_GT(mean_strehl_check(later, true), mean_strehl_check(r, true));
}

TEST(Simulate, NeedsAPastOffsetAndSaneOptions) {
  const SystemGeometry g = field_geometry();
  Options o = quick();
  o.frames = 0;
  EXPECT_THROW(simulate(g, test::atmosphere_of(g), o), std::invalid_argument);
  GeometryConfig single = g.config();
  single.offsets_frames = {0};
  const SystemGeometry s(single);
  EXPECT_THROW(simulate(s, test::atmosphere_of(s), quick()), std::invalid_argument);
  o = quick();
  o.check_burn_in = o.burn_in + 1;  // the check pair cannot start before the run
  EXPECT_THROW(simulate(g, test::atmosphere_of(g), o), std::invalid_argument);
  o = quick();
  o.check_iterations = -1;
  EXPECT_THROW(simulate(g, test::atmosphere_of(g), o), std::invalid_argument);
}

}  // namespace
}  // namespace tomo::moao
