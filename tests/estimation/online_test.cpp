// The estimator thread beside the live loop: it follows the simulated winds and hands them to
// the reconstructor, counts what it drops, and never allocates on the real-time thread.
#include "estimation/online.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "core/config.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tests/support/test_geometry.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"

namespace tomo {
namespace {

using test::kTwoLayers;

void wait_until_consumed(const OnlineEstimator<float>& est, std::uint64_t n) {
  for (int i = 0; i < 20000 && est.consumed() < n; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

// Frames 0 to n - 1 of the simulated atmosphere of `truth` (frozen flow, with noise) through
// `rec`, each handed to `est`; the last frame, for one more.
Vec<float> feed(const Configuration& truth, const SystemGeometry& g, Reconstructor<float>& rec,
                OnlineEstimator<float>& est, int n) {
  sim::ScreenOptions so;
  so.duration_s = (n + 1) / g.frame_rate_hz();
  const sim::FrozenFlowAtmosphere atm(truth.atmosphere, g, 1, so);
  const sim::ShTelemetry wfs(g, atm, 2, 2, true);
  Eigen::VectorXd slopes(g.n_slopes());
  Vec<float> frame(g.n_slopes());
  for (int k = 0; k < n; ++k) {
    wfs.frame(wfs.frame_time(k), slopes);
    frame = slopes.cast<float>();
    const FrameStatus st = rec.reconstruct(frame);
    EXPECT_TRUE(st.ok());
    EXPECT_TRUE(est.push(frame, st.frame));
  }
  wfs.frame(wfs.frame_time(n), slopes);
  return slopes.cast<float>();
}

// The reconstructor and estimator of the tests: 4 iterations (the layers good enough for the
// winds, as tomo wind's), 1 thread; the delays 10 to 160 ms of the wind estimator's test and
// a ring that holds every frame (the tests feed faster than real time).
ReconstructorOptions test_reconstructor() {
  ReconstructorOptions ro;
  ro.iterations = 4;
  ro.threads = 1;
  return ro;
}
OnlineEstimatorOptions test_estimator() {
  OnlineEstimatorOptions o;
  o.delays_s = {0.01, 0.02, 0.04, 0.08, 0.16};
  o.ring_frames = 1024;
  return o;
}

// What the estimator has published once `ready` holds of it (or after 20 s).
template <class Ready>
OnlineEstimate wait_for(const OnlineEstimator<float>& est, Ready ready) {
  OnlineEstimate e;
  for (int i = 0; i < 20000; ++i) {
    e = est.latest();
    if (ready(e)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return e;
}

// A single time-step reconstructor (which needs no wind) configured with winds of 0: the
// estimator's first window (1 s, 400 frames) finds the simulated winds within 0.8 m/s and the
// reconstructor takes them at a frame boundary.
TEST(OnlineEstimator, FindsTheWindsAndHandsThemToTheReconstructor) {
  const Configuration truth = parse_configuration(kTwoLayers);
  const SystemGeometry g = parse_config(kTwoLayers, {"atmosphere.layers.0.wind_speed_ms=0",
                                                     "atmosphere.layers.1.wind_speed_ms=0"});
  Reconstructor<float> rec(g, test_reconstructor());
  OnlineEstimatorOptions o = test_estimator();
  o.window_s = 1.0;
  OnlineEstimator<float> est(rec, o);
  EXPECT_EQ(est.window_frames(), 400);
  EXPECT_EQ(est.delays_frames(), (std::vector<int>{4, 8, 16, 32, 64}));

  const Vec<float> next = feed(truth, g, rec, est, 400);
  wait_until_consumed(est, 400);
  const OnlineEstimate e = wait_for(est, [](const OnlineEstimate& x) { return x.windows > 0; });
  ASSERT_EQ(e.windows, 1u);
  EXPECT_EQ(e.last_frame, 399u);
  EXPECT_EQ(est.dropped(), 0u);
  ASSERT_EQ(e.wind_x_ms.size(), 2u);
  for (std::size_t l = 0; l < 2; ++l) {
    const Layer& t = truth.atmosphere.layers[l];
    EXPECT_TRUE(e.reliable[l]) << l;
    EXPECT_LT(std::hypot(e.wind_x_ms[l] - t.wind_x_ms, e.wind_y_ms[l] - t.wind_y_ms), 0.8) << l;
  }
  EXPECT_EQ(e.applied, 1u) << e.error;
  EXPECT_TRUE(e.error.empty()) << e.error;
  // The next frame takes the new model.
  const FrameStatus st = rec.reconstruct(next);
  EXPECT_TRUE(st.model_updated);
  for (std::size_t l = 0; l < 2; ++l) {
    EXPECT_DOUBLE_EQ(rec.geometry().layers()[l].wind_x_ms, e.wind_x_ms[l]);
    EXPECT_DOUBLE_EQ(rec.geometry().layers()[l].wind_y_ms, e.wind_y_ms[l]);
  }
}

// With `profile`, the SLODAR profile of the slopes too, fitted at the layers and handed to
// update_profile: one profile window of 1 s (400 frames of one atmosphere, so the fractions
// are rough: within 0.2).
TEST(OnlineEstimator, EstimatesTheProfileAndHandsItToTheReconstructor) {
  const Configuration truth = parse_configuration(kTwoLayers);
  const SystemGeometry& g = truth.geometry;
  Reconstructor<float> rec(g, test_reconstructor());
  OnlineEstimatorOptions o = test_estimator();
  o.profile = true;
  o.profile_window_s = 1.0;
  OnlineEstimator<float> est(rec, o);
  const Vec<float> next = feed(truth, g, rec, est, 400);
  const OnlineEstimate e =
      wait_for(est, [](const OnlineEstimate& x) { return x.profiles > 0 && x.windows > 0; });
  ASSERT_EQ(e.profiles, 1u) << e.error;
  ASSERT_EQ(e.cn2_fraction.size(), 2u);
  EXPECT_NEAR(e.cn2_fraction[0] + e.cn2_fraction[1], 1.0, 1e-12);
  for (std::size_t l = 0; l < 2; ++l)
    EXPECT_NEAR(e.cn2_fraction[l], truth.atmosphere.layers[l].cn2_fraction, 0.2) << l;
  EXPECT_GT(e.r0_m, 0.1);
  EXPECT_LT(e.r0_m, 0.2);
  EXPECT_EQ(e.applied, 2u) << e.error;  // the winds and the profile
  const FrameStatus st = rec.reconstruct(next);
  EXPECT_TRUE(st.model_updated);
  for (std::size_t l = 0; l < 2; ++l)
    EXPECT_NEAR(rec.geometry().layers()[l].cn2_fraction, e.cn2_fraction[l], 1e-12) << l;
}

// A full ring drops the frame and counts it; every frame offered is either consumed or
// dropped; one frame in feed_every is offered; push allocates nothing.
TEST(OnlineEstimator, CountsWhatItDropsAndAllocatesNothingOnThePush) {
  const SystemGeometry g = parse_config(kTwoLayers);
  ReconstructorOptions ro;
  ro.threads = 1;
  Reconstructor<float> rec(g, ro);
  OnlineEstimatorOptions o;
  o.delays_s = {0.01, 0.02};
  o.ring_frames = 2;
  o.feed_every = 2;
  o.window_s = 10.0;  // no estimate during the test
  OnlineEstimator<float> est(rec, o);
  const Vec<float> frame = Vec<float>::Zero(g.n_slopes());
  int taken = 0;
  const std::size_t before = allocation_count();
  for (int k = 0; k < 2000; ++k) taken += est.push(frame, std::uint64_t(k)) ? 1 : 0;
  EXPECT_EQ(allocation_count() - before, 0u);
  wait_until_consumed(est, std::uint64_t(taken));
  EXPECT_EQ(est.consumed(), std::uint64_t(taken));
  EXPECT_EQ(est.consumed() + est.dropped(), 1000u);  // one in two offered
  EXPECT_GT(est.dropped(), 0u);  // the estimator's add() takes longer than a push
}

TEST(OnlineEstimator, RefusesOptionsOutOfRangeNamingThem) {
  const SystemGeometry g = parse_config(kTwoLayers);
  Reconstructor<float> rec(g);
  auto refused = [&](OnlineEstimatorOptions o, const std::string& key) {
    try {
      OnlineEstimator<float> est(rec, o);
      ADD_FAILURE() << key;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  OnlineEstimatorOptions o;
  o.delays_s = {0.001};  // under one frame at 400 Hz
  refused(o, "delays_s[0]");
  o.delays_s = {0.01, 0.011};  // both 4 frames
  refused(o, "delays_s[1]");
  o = {};
  o.window_s = 0.2;  // the longest delay is 0.2 s
  refused(o, "window_s");
  o = {};
  o.ring_frames = 1;
  refused(o, "ring_frames");
  o = {};
  o.feed_every = 0;
  refused(o, "feed_every");
  o = {};
  o.profile = true;
  o.profile_window_s = 0.1;
  refused(o, "profile_window_s");
}

}  // namespace
}  // namespace tomo
