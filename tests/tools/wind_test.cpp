// Wind estimation: the correlation-peak velocity of patterns moving at known velocities, and
// the winds estimated end to end from reconstructed layers against the simulated ones.
#include "tools/wind/wind.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "core/config.hpp"
#include "sim/atmosphere.hpp"
#include "sim/phase_screen.hpp"
#include "tests/support/test_geometry.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"

namespace tomo::wind {
namespace {

// Frames of an n x n window with nodes `dx` apart over a von Karman screen (nodes 0.25 m
// apart, periodic: no subharmonics) moving at (vx, vy): frame k sees opd(x - v t_k).
void feed(PatternVelocity& est, int n, double dx, double rate, double vx, double vy, int frames,
          std::uint64_t seed = 3) {
  const sim::PhaseScreen screen =
      sim::make_von_karman_screen(256, 0.25, 0.15, 30.0, 1.0, seed, /*subharmonics=*/false);
  std::vector<double> w(std::size_t(n) * n);
  for (int k = 0; k < frames; ++k) {
    const double t = k / rate;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        w[std::size_t(j) * n + i] = screen.sample(10.0 + i * dx - vx * t, 12.0 + j * dx - vy * t);
    est.add(w.data());
  }
}

TEST(PatternVelocity, FindsTheVelocityOfAMovingScreen) {
  for (auto [vx, vy] : {std::pair{7.3, -4.1}, std::pair{-12.0, 20.5}, std::pair{0.4, 3.0}}) {
    PatternVelocity est(32, 0.5, 100.0, {5, 10, 20, 40});
    feed(est, 32, 0.5, 100.0, vx, vy, 200);
    const auto e = est.estimate();
    // Within 2% of the speed (the bilinear sampling of the screen smooths it by an amount
    // that depends on the sub-node position) plus 0.1 m/s (a tenth of a node over the 40
    // frames of the longest delay: the parabola's own bias).
    const double tol = 0.02 * std::hypot(vx, vy) + 0.1;
    EXPECT_NEAR(e.vx_ms, vx, tol) << vx << ", " << vy;
    EXPECT_NEAR(e.vy_ms, vy, tol) << vx << ", " << vy;
    ASSERT_EQ(e.delays_frames, (std::vector<int>{5, 10, 20, 40}));
    // A frozen pattern keeps its correlation; the fit uses the delays that moved 2 nodes
    // (1 m) but less than the search region's half-width (16 nodes, 8 m).
    for (std::size_t k = 0; k < e.used.size(); ++k) {
      const double tau = e.delays_frames[k] / 100.0;
      const bool inside = std::abs(vx * tau) < 7.75 && std::abs(vy * tau) < 7.75;
      EXPECT_EQ(e.used[k], inside && std::hypot(vx, vy) * tau >= 1.0) << k;
      if (inside) {
        EXPECT_GT(e.peak_correlation[k], 0.8);
      }
    }
  }
}

TEST(PatternVelocity, IsZeroWhenStaticAndWithinAHundredthOfANodeOnWholeNodes) {
  PatternVelocity still(24, 0.5, 100.0, {4, 8});
  feed(still, 24, 0.5, 100.0, 0.0, 0.0, 50);
  // The spectra are kept in float: zero to float rounding (1e-6 m/s is 2e-7 of a node here).
  const auto s = still.estimate();
  EXPECT_NEAR(s.vx_ms, 0.0, 1e-6);
  EXPECT_NEAR(s.vy_ms, 0.0, 1e-6);
  EXPECT_NEAR(s.peak_correlation[0], 1.0, 1e-6);
  // One node (0.25 m, on the screen's own nodes) per frame along -y: 25 m/s at 100 Hz. The
  // window is then an exact copy of the screen, shifted; the parabola leaves under a hundredth
  // of a node over the 6 frames of the longest delay (0.01 x 0.25 m / 0.06 s = 0.04 m/s).
  PatternVelocity moving(24, 0.25, 100.0, {3, 6});
  feed(moving, 24, 0.25, 100.0, 0.0, -25.0, 60);
  const auto m = moving.estimate();
  EXPECT_NEAR(m.vx_ms, 0.0, 0.04);
  EXPECT_NEAR(m.vy_ms, -25.0, 0.04);
}

TEST(PatternVelocity, RefusesBadSetUpsAndTooFewFrames) {
  EXPECT_THROW(PatternVelocity(3, 0.5, 100, {1}), std::invalid_argument);
  EXPECT_THROW(PatternVelocity(8, 0.0, 100, {1}), std::invalid_argument);
  EXPECT_THROW(PatternVelocity(8, 0.5, 100, {}), std::invalid_argument);
  EXPECT_THROW(PatternVelocity(8, 0.5, 100, {0, 2}), std::invalid_argument);
  EXPECT_THROW(PatternVelocity(8, 0.5, 100, {2, 2}), std::invalid_argument);
  PatternVelocity est(8, 0.5, 100, {3});
  feed(est, 8, 0.5, 100, 1.0, 0.0, 3);
  EXPECT_THROW((void)est.estimate(), std::logic_error);
  feed(est, 8, 0.5, 100, 1.0, 0.0, 1);
  EXPECT_NO_THROW((void)est.estimate());
}

// A window fixed on one simulated layer (6 m/s at 30 deg) at 50 Hz, frozen or boiling with an
// e-folding time of 0.1 s: the fitted decay rate of the peak is the simulated one.
PatternVelocity::Estimate decay_of(const std::string& boiling) {
  const SystemGeometry g = parse_config(tomo::test::kTwoLayers);
  AtmosphereConfig atm{.r0_m = 0.15, .outer_scale_m = 30.0, .layers = {g.layers()[0]}};
  atm.layers[0].cn2_fraction = 1.0;
  sim::ScreenOptions so;
  so.duration_s = 3.5;
  so.boiling = sim::parse_boiling(boiling, 1.0, 0.02);
  sim::FrozenFlowAtmosphere a(atm, g, 11, so);
  const int n = 32, frames = 150;
  const double dx = 0.25, rate = 50.0;
  PatternVelocity est(n, dx, rate, {1, 3, 5, 10});
  std::vector<double> w(std::size_t(n) * n);
  for (int k = 0; k < frames; ++k) {
    const double t = k / rate;
    a.advance(t, t);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) w[std::size_t(j) * n + i] = a.opd(0, -4 + i * dx, -4 + j * dx, t);
    est.add(w.data());
  }
  return est.estimate();
}

TEST(PatternVelocity, FitsTheDecayOfTheCorrelationPeak) {
  // Frozen flow: the peak keeps its height, less what the bilinear sampling of the screen at
  // moving sub-node positions smooths away (about 10%, at every delay alike).
  const auto frozen = decay_of("frozen");
  ASSERT_TRUE(frozen.decay_fitted);
  EXPECT_LT(std::abs(frozen.decay_rate_per_s), 0.5);
  EXPECT_GT(frozen.decay_intercept, 0.8);
  // Boiling at 10/s: within 15% (one realisation of 150 frames), the intercept the frozen one.
  const auto boiling = decay_of("0.1");
  ASSERT_TRUE(boiling.decay_fitted);
  EXPECT_NEAR(boiling.decay_rate_per_s, 10.0, 1.5);
  EXPECT_NEAR(boiling.decay_intercept, frozen.decay_intercept, 0.1);
  // The winds are still found.
  EXPECT_NEAR(boiling.vx_ms, 6.0 * std::cos(30 * kDeg), 0.5);
  EXPECT_NEAR(boiling.vy_ms, 6.0 * std::sin(30 * kDeg), 0.5);
}

// The message of the std::invalid_argument that f throws ("accepted" when it throws none).
template <class F>
std::string message(F f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return std::string(e.what());
  }
  return std::string("accepted");
}

TEST(ChooseTimeStep, KeepsTheDecayRatioOfTheLayersThatMatter) {
  // ln(1 / 0.7) / r: 35.7 ms at 10/s, 71.3 ms at 5/s; the 2% layer does not count.
  TimeStep t = choose_time_step({5.0, 10.0, 50.0}, {0.6, 0.38, 0.02}, 1000.0);
  EXPECT_EQ(t.limiting_layer, 1);
  EXPECT_EQ(t.frames, 35);
  EXPECT_DOUBLE_EQ(t.dt_s, 0.035);
  // With the third layer counted, it sets dt (7.1 ms).
  t = choose_time_step({5.0, 10.0, 50.0}, {0.6, 0.38, 0.02}, 1000.0, 0.7, 0.01);
  EXPECT_EQ(t.limiting_layer, 2);
  EXPECT_EQ(t.frames, 7);
  // The paper's rule for its fastest layer (33 m/s, f = 1 - 5.546 dt) as an exponential:
  // f >= 0.7 for dt <= 64 ms (its linear law: 54 ms).
  t = choose_time_step({0.157 * 33 + 0.365}, {1.0}, 800.0);
  EXPECT_EQ(t.frames, 51);
  // Nothing decays: the longest dt; at least one frame whatever the rate.
  t = choose_time_step({0.0, 0.0}, {0.5, 0.5}, 800.0, 0.7, 0.05, 0.1);
  EXPECT_EQ(t.limiting_layer, -1);
  EXPECT_EQ(t.frames, 80);
  EXPECT_EQ(choose_time_step({1e6}, {1.0}, 800.0).frames, 1);
  // Refusals name the value.
  EXPECT_NE(message([] {
              (void)choose_time_step({1.0}, {0.5, 0.5}, 800.0);
            }).find("1 rates and 2"),
            std::string::npos);
  EXPECT_NE(message([] { (void)choose_time_step({1.0}, {1.0}, 800.0, 1.0); }).find("threshold 1"),
            std::string::npos);
  EXPECT_NE(message([] { (void)choose_time_step({-1.0}, {1.0}, 800.0); }).find("rate -1"),
            std::string::npos);
  EXPECT_NE(message([] { (void)choose_time_step({1.0}, {1.0}, 0.0); }).find("frame rate 0"),
            std::string::npos);
  EXPECT_NE(message([] {
              (void)choose_time_step({1.0}, {1.0}, 800.0, 0.7, 0.05, 0.0);
            }).find("max_dt_s 0"),
            std::string::npos);
  EXPECT_NE(message([] {
              (void)choose_time_step({1.0}, {1.0}, 800.0, 0.7, std::nan(""), 0.2);
            }).find("min_fraction nan"),
            std::string::npos);
}

TEST(ChoosePreviousSteps, TakesAStepPerNodeTheFastestLayerThatMattersMoves) {
  // dt 100 ms: 20 m/s on a 0.5 m grid moves 4 nodes, 6 m/s 1.2 nodes; the 2% layer at 60 m/s
  // does not count.
  const TimeStep dt{0.1, 80, 0};
  PreviousSteps p =
      choose_previous_steps({6.0, 20.0, 60.0}, {0.5, 0.5, 0.5}, {0.6, 0.38, 0.02}, dt, 8);
  EXPECT_EQ(p.steps, 4);
  EXPECT_EQ(p.fastest_layer, 1);
  EXPECT_EQ(
      choose_previous_steps({6.0, 20.0, 60.0}, {0.5, 0.5, 0.5}, {0.6, 0.38, 0.02}, dt, 3).steps,
      3);  // the cap
  // Two nodes a step: 2 steps; on a grid twice as coarse the same.
  EXPECT_EQ(choose_previous_steps({20.0}, {0.5}, {1.0}, dt, 8, 0.05, 2.0).steps, 2);
  EXPECT_EQ(choose_previous_steps({20.0}, {1.0}, {1.0}, dt, 8).steps, 2);
  // Counted from 1%: the 60 m/s layer sets it (12 nodes), capped by dt's frames.
  p = choose_previous_steps({6.0, 20.0, 60.0}, {0.5, 0.5, 0.5}, {0.6, 0.38, 0.02},
                            TimeStep{0.01, 8, 0}, 16, 0.01);
  EXPECT_EQ(p.fastest_layer, 2);
  EXPECT_EQ(p.steps, 1);  // 60 m/s x 10 ms = 1.2 nodes
  p = choose_previous_steps({60.0}, {0.05}, {1.0}, TimeStep{0.01, 8, 0}, 16);
  EXPECT_EQ(p.steps, 8);  // 12 nodes, 8 frames
  // Nothing moves a node (a layer of unknown wind given 0): one step, no layer.
  p = choose_previous_steps({0.0, 4.0}, {0.5, 0.5}, {0.5, 0.5}, dt, 8);
  EXPECT_EQ(p.steps, 1);
  EXPECT_EQ(p.fastest_layer, -1);
  EXPECT_NE(message([&] {
              (void)choose_previous_steps({1.0}, {0.5, 0.5}, {1.0}, dt, 2);
            }).find("1 speeds, 2 spacings and 1 fractions"),
            std::string::npos);
  EXPECT_NE(message([&] {
              (void)choose_previous_steps({-1.0}, {0.5}, {1.0}, dt, 2);
            }).find("layer 0 speed -1"),
            std::string::npos);
  EXPECT_NE(message([&] {
              (void)choose_previous_steps({1.0}, {0.0}, {1.0}, dt, 2);
            }).find("layer 0 spacing 0"),
            std::string::npos);
  EXPECT_NE(
      message([&] { (void)choose_previous_steps({1.0}, {0.5}, {1.0}, dt, 0); }).find("max_steps 0"),
      std::string::npos);
  EXPECT_NE(message([&] {
              (void)choose_previous_steps({1.0}, {0.5}, {1.0}, TimeStep{}, 2);
            }).find("time step of 0 frames"),
            std::string::npos);
  EXPECT_NE(message([&] {
              (void)choose_previous_steps({1.0}, {0.5}, {1.0}, dt, 2, 0.05, 0.0);
            }).find("min_shift_nodes 0"),
            std::string::npos);
}

TEST(WindError, IsAlongAndAcrossTheTrueWind) {
  const WindError a = wind_error(6, 8, 3, 4), b = wind_error(-1, 7, 3, 4),
                  c = wind_error(1, 2, 0, 0);
  EXPECT_NEAR(a.parallel_ms, 5, 1e-12);
  EXPECT_NEAR(a.perpendicular_ms, 0, 1e-12);
  EXPECT_NEAR(b.parallel_ms, 0, 1e-12);
  EXPECT_NEAR(b.perpendicular_ms, 5, 1e-12);
  EXPECT_NEAR(c.parallel_ms, 1, 1e-12);
  EXPECT_NEAR(c.perpendicular_ms, 2, 1e-12);
}

// 8 m, 16 x 16 subapertures, 4 NGS on a 30 arcsec ring, two layers with different winds.
using tomo::test::kTwoLayers;

TEST(EstimateWinds, FindsEachLayersWindFromTheReconstructedLayers) {
  const SystemGeometry g = parse_config(kTwoLayers);
  Options o;
  o.frames = 400;
  o.burn_in = 50;
  o.delays_s = {0.01, 0.02, 0.04, 0.08, 0.16};
  o.threads = 2;
  const Result r = estimate_winds(g, tomo::test::atmosphere_of(g), o);
  EXPECT_EQ(r.frames_not_ok, 0);
  EXPECT_EQ(r.delays_frames, (std::vector<int>{4, 8, 16, 32, 64}));
  const std::vector<LayerWind>& w = r.layers;
  ASSERT_EQ(w.size(), 2u);
  for (const LayerWind& l : w) {
    ASSERT_TRUE(l.has_truth);
    EXPECT_EQ(l.window_nodes, 17);
    EXPECT_TRUE(l.estimate.reliable);
    const WindError e = wind_error(l.estimate.vx_ms, l.estimate.vy_ms, l.true_x_ms, l.true_y_ms);
    EXPECT_LT(std::hypot(e.parallel_ms, e.perpendicular_ms), 0.8) << l.altitude_m << " m";
  }
  o.delays_s = {0.001};  // less than a frame
  EXPECT_THROW(estimate_winds(g, tomo::test::atmosphere_of(g), o), std::invalid_argument);
  o.delays_s = {0.01, 0.011};  // both 4 frames at 400 Hz
  EXPECT_THROW(estimate_winds(g, tomo::test::atmosphere_of(g), o), std::invalid_argument);
}

TEST(LayerWindEstimator, CentresEachWindowOnTheAsterismAtItsAltitude) {
  // An asterism off axis, centred on (40, 10) arcsec, with an LGS: at altitude h the window is
  // the narrowest beam's footprint, D (1 - h/H), centred on h theta_centre.
  const SystemGeometry g =
      parse_config(kTwoLayers, {"wfs=[{x_arcsec: 30, y_arcsec: 10}, {x_arcsec: 50, y_arcsec: 10},"
                                " {x_arcsec: 40, y_arcsec: 10, range_m: 90000}]"});
  const LayerWindEstimator est(g, {2});
  ASSERT_EQ(est.n_layers(), 2);
  for (int l = 0; l < 2; ++l) {
    const double h = g.layers()[std::size_t(l)].altitude_m;
    const double width = 8.0 * (1 - h / 90000), dx = est.dx_m(l);
    EXPECT_DOUBLE_EQ(dx, 0.5);
    EXPECT_EQ(est.window_nodes(l), int(std::lround(width / dx)) + 1) << h;
    EXPECT_NEAR(est.window_x0_m(l), h * 40 * kArcsec - width / 2, dx / 2 + 1e-9) << h;
    EXPECT_NEAR(est.window_y0_m(l), h * 10 * kArcsec - width / 2, dx / 2 + 1e-9) << h;
  }
  // At 6 km the window is 1.16 m off axis and 0.53 m narrower: it starts 1.43 m further on.
  EXPECT_GT(est.window_x0_m(1), est.window_x0_m(0) + 1.0);
}

TEST(LayerWindEstimator, AllocatesNothingPerFrameAndChecksTheLayersLength) {
  const SystemGeometry g = parse_config(kTwoLayers);
  LayerWindEstimator est(g, {2, 4});
  ASSERT_EQ(est.n_layers(), 2);
  const Vec<float> x = Vec<float>::Random(g.n_unknowns());
  est.add(x);  // the first frame: nothing is left to allocate after construction either
  const std::size_t before = allocation_count();
  for (int k = 0; k < 50; ++k) est.add(x);
  EXPECT_EQ(allocation_count() - before, 0u);
  EXPECT_THROW(est.add(Vec<float>(g.n_unknowns() - 1)), std::invalid_argument);
  // A static pattern: every layer at rest (to the float rounding of the spectra).
  for (const auto& e : est.estimate()) {
    EXPECT_NEAR(e.vx_ms, 0.0, 1e-6);
    EXPECT_NEAR(e.vy_ms, 0.0, 1e-6);
  }
}

}  // namespace
}  // namespace tomo::wind
