// Boiling atmosphere (sim/atmosphere.hpp): the pattern moves with the wind and decorrelates
// as the AR(1) keyframes say; frozen flow is untouched; bad options and going back in time
// are refused.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo::sim {
namespace {

using tomo::test::atmosphere_of;
using tomo::test::kTwoLayers;

// The second x differences of layer l's pattern (whose spectrum, f^4 f^(-11/3), is nearly
// white, so that their sample correlations have a small error) at time t on a grid of spacing dx over the t = 0
// footprint box that moves with the layer's wind (the same screen points at every t: frozen
// flow repeats them exactly).
std::vector<double> moving_curvatures(const FrozenFlowAtmosphere& atm, int l, double t) {
  const ScreenLayout& s = atm.layout(l);
  const int n = int(std::floor(std::min(s.extent_x, s.extent_y) / s.dx)) - 1;
  const double x0 = 0.5 * (s.n * s.dx - s.extent_x) - s.origin_x;
  const double y0 = 0.5 * (s.n * s.dx - s.extent_y) - s.origin_y;
  const double vx = atm.layer(l).wind_x_ms, vy = atm.layer(l).wind_y_ms;
  std::vector<double> g;
  for (int j = 0; j < n; ++j)
    for (int i = 1; i + 1 < n; ++i) {
      const double x = x0 + i * s.dx + vx * t, y = y0 + j * s.dx + vy * t;
      g.push_back(atm.opd(l, x + s.dx, y, t) - 2 * atm.opd(l, x, y, t) +
                  atm.opd(l, x - s.dx, y, t));
    }
  return g;
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
  double ab = 0, aa = 0, bb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ab += a[i] * b[i];
    aa += a[i] * a[i];
    bb += b[i] * b[i];
  }
  return ab / std::sqrt(aa * bb);
}

double mean_square(const std::vector<double>& a) {
  double s = 0;
  for (double v : a) s += v * v;
  return s / double(a.size());
}

TEST(Boiling, RatesFollowThePapersDecayRatio) {
  // f(dt, v) = 1 - (0.157 v + 0.365) dt: f = 0.7 at 54 ms for v = 33 m/s (the paper's dt).
  const Boiling paper = parse_boiling("paper");
  EXPECT_EQ(paper.model, Boiling::Model::kPaper);
  EXPECT_NEAR(0.3 / paper.rate_per_s(33.0), 0.054, 0.0005);
  EXPECT_DOUBLE_EQ(parse_boiling("paper", 2.0).rate_per_s(-10.0), 2.0 * (1.57 + 0.365));
  const Boiling t = parse_boiling("0.25");
  EXPECT_EQ(t.model, Boiling::Model::kTime);
  EXPECT_DOUBLE_EQ(t.rate_per_s(0.0), 4.0);
  EXPECT_DOUBLE_EQ(t.rate_per_s(40.0), 4.0);
  EXPECT_EQ(parse_boiling("frozen").rate_per_s(30.0), 0.0);
}

TEST(Boiling, BadOptionsAreRefusedByValue) {
  auto message = [](const std::string& model, double scale, double step) {
    try {
      (void)parse_boiling(model, scale, step);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message("boil", 1, 0.01).find("'boil'"), std::string::npos);
  EXPECT_NE(message("-0.1", 1, 0.01).find("'-0.1'"), std::string::npos);
  EXPECT_NE(message("0.1s", 1, 0.01).find("expected frozen, paper"), std::string::npos);
  EXPECT_NE(message("nan", 1, 0.01).find("'nan'"), std::string::npos);
  EXPECT_NE(message("paper", 0, 0.01).find("scale 0"), std::string::npos);
  EXPECT_NE(message("paper", 1, 0).find("step 0"), std::string::npos);
  EXPECT_NE(message("paper", 1, 2).find("step 2"), std::string::npos);
}

TEST(Boiling, FrozenFlowIsTheDefaultAndRepeatsThePatternExactly) {
  const SystemGeometry g = parse_config(kTwoLayers);
  const FrozenFlowAtmosphere atm(atmosphere_of(g), g, 5);
  EXPECT_FALSE(atm.boiling());
  EXPECT_TRUE(atm.covers(-3.0));
  for (int l = 0; l < atm.n_layers(); ++l) {
    EXPECT_EQ(atm.decorrelation_rate_per_s(l), 0.0);
    const std::vector<double> a = moving_curvatures(atm, l, 0.0),
                              b = moving_curvatures(atm, l, 0.37);
    EXPECT_GT(correlation(a, b), 1 - 1e-9);
  }
}

TEST(Boiling, TheMovingPatternDecorrelatesAtTheRate) {
  const SystemGeometry g = parse_config(kTwoLayers);
  ScreenOptions so;
  so.duration_s = 1.0;
  so.boiling = parse_boiling("0.05", 1.0, 0.01);  // r = 20/s, a = exp(-0.2) per keyframe
  FrozenFlowAtmosphere atm(atmosphere_of(g), g, 7, so);
  ASSERT_TRUE(atm.boiling());
  EXPECT_DOUBLE_EQ(atm.decorrelation_rate_per_s(0), 20.0);
  EXPECT_FALSE(atm.covers(0.0));  // keyframe 1 is not made yet
  // Lags of 1, 2 and 5 keyframes from starts 0.1 s apart (whose innovations are independent):
  // the correlation of the curvatures is exp(-r tau) up to the sampling error of some 5000
  // values per layer and start, averaged over 18 (well under 0.01).
  const std::vector<int> lags = {1, 2, 5};
  std::vector<double> sum(lags.size(), 0.0);
  int starts = 0;
  for (int k0 = 0; k0 <= 80; k0 += 10, ++starts) {
    atm.advance(k0 * 0.01, (k0 + 5) * 0.01);
    for (int l = 0; l < atm.n_layers(); ++l) {
      const std::vector<double> a = moving_curvatures(atm, l, k0 * 0.01);
      for (std::size_t m = 0; m < lags.size(); ++m)
        sum[m] += correlation(a, moving_curvatures(atm, l, (k0 + lags[m]) * 0.01));
    }
  }
  for (std::size_t m = 0; m < lags.size(); ++m)
    EXPECT_NEAR(sum[m] / (starts * atm.n_layers()), std::exp(-20.0 * 0.01 * lags[m]), 0.01)
        << lags[m] << " keyframes";
}

TEST(Boiling, TheVarianceStaysTheScreensBetweenKeyframes) {
  const SystemGeometry g = parse_config(kTwoLayers);
  ScreenOptions so;
  so.duration_s = 1.0;
  so.boiling = parse_boiling("0.02", 1.0, 0.01);  // a = exp(-0.5): interpolation matters
  FrozenFlowAtmosphere atm(atmosphere_of(g), g, 8, so);
  ScreenOptions still = so;
  still.boiling = {};
  const FrozenFlowAtmosphere frozen(atmosphere_of(g), g, 8, still);
  for (int l = 0; l < atm.n_layers(); ++l) {
    // Keyframe 0 is the frozen screen.
    atm.advance(0.0, 0.0);
    EXPECT_EQ(moving_curvatures(atm, l, 0.0), moving_curvatures(frozen, l, 0.0));
  }
  // Mid-interval samples, averaged over 40 intervals: the mean square curvature is the frozen
  // screen's expectation; without the normalisation it would be (1 + a) / 2 = 0.80 of it.
  std::vector<double> ratio(std::size_t(atm.n_layers()), 0.0), keyed(ratio);
  const int n = 40;
  for (int k = 0; k < n; ++k) {
    atm.advance(k * 0.01, (k + 1) * 0.01);
    for (int l = 0; l < atm.n_layers(); ++l) {
      ratio[std::size_t(l)] += mean_square(moving_curvatures(atm, l, (k + 0.5) * 0.01)) / n;
      keyed[std::size_t(l)] += mean_square(moving_curvatures(atm, l, k * 0.01)) / n;
    }
  }
  for (int l = 0; l < atm.n_layers(); ++l)
    EXPECT_NEAR(ratio[std::size_t(l)] / keyed[std::size_t(l)], 1.0, 0.02) << "layer " << l;
}

TEST(Boiling, TimeOnlyGoesForwardAndTelemetryChecksTheKeyframes) {
  const SystemGeometry g = parse_config(kTwoLayers);
  ScreenOptions so;
  so.duration_s = 1.0;
  so.boiling = parse_boiling("paper", 1.0, 0.01);
  FrozenFlowAtmosphere atm(atmosphere_of(g), g, 9, so);
  const ShTelemetry tel(g, atm, 2, 1, /*noise=*/false);
  Eigen::VectorXd slopes(tel.n_slopes());
  EXPECT_THROW(tel.frame(0.0, slopes), std::logic_error);
  atm.advance(0.1, 0.2);
  EXPECT_TRUE(atm.covers(0.1) && atm.covers(0.2) && atm.covers(0.15));
  EXPECT_FALSE(atm.covers(0.09));
  EXPECT_FALSE(atm.covers(0.21));
  EXPECT_NO_THROW(tel.frame(0.15, slopes));
  EXPECT_THROW(tel.frame(0.25, slopes), std::logic_error);
  const std::size_t held = atm.memory_bytes();
  EXPECT_THROW(atm.advance(0.05, 0.3), std::logic_error);
  EXPECT_THROW(atm.advance(0.3, 0.2), std::invalid_argument);
  EXPECT_THROW(atm.advance(0.1, 1e7), std::invalid_argument);  // 1e9 keyframes: beyond memory
  EXPECT_THROW(atm.advance(0.1, std::numeric_limits<double>::infinity()), std::invalid_argument);
  // The refused calls changed nothing.
  EXPECT_TRUE(atm.covers(0.1) && atm.covers(0.2));
  EXPECT_FALSE(atm.covers(0.25));
  EXPECT_FALSE(atm.covers(std::numeric_limits<double>::infinity()));
  EXPECT_EQ(atm.memory_bytes(), held);
  // The keyframes held are the window's: 0.1 .. 0.2 s and the next one (memory stays bounded).
  const std::size_t screens = atm.memory_bytes();
  atm.advance(0.5, 0.6);
  EXPECT_EQ(atm.memory_bytes(), screens);
}

}  // namespace
}  // namespace tomo::sim
