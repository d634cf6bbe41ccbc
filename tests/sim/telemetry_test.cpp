// Frozen-flow atmosphere and SH telemetry: plane gradients, frozen flow, the trapezoidal slope
// formula, determinism, noise statistics, screen layout.
#include "sim/telemetry.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>

#include "core/config.hpp"
#include "operators/sh_gradient.hpp"
#include "sim/atmosphere.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo::sim {
namespace {

// Replaces every screen by a plane of gradient grad[l] (screen coordinates, so also layer
// coordinates): opd = gx X + gy Y.
void install_planes(FrozenFlowAtmosphere& atm, const std::vector<std::array<double, 2>>& grad) {
  for (int l = 0; l < atm.n_layers(); ++l) {
    PhaseScreen& s = atm.screen(l);
    for (int j = 0; j < s.n; ++j)
      for (int i = 0; i < s.n; ++i) s.at(i, j) = grad[l][0] * i * s.dx + grad[l][1] * j * s.dx;
  }
}

TEST(Atmosphere, PlaneLayersGiveTheirGradientTimesTheCone) {
  const Configuration config = load_configuration("small");
  const SystemGeometry& g = config.geometry;
  FrozenFlowAtmosphere atm(config, 1);
  ASSERT_EQ(atm.n_layers(), 2);
  const std::vector<std::array<double, 2>> grad = {{{1.3e-6, -0.4e-6}}, {{-0.7e-6, 2.1e-6}}};
  install_planes(atm, grad);
  const ShTelemetry tel(g, atm, kDefaultSimOversampling, 5, /*noise=*/false);
  ASSERT_EQ(tel.n_slopes(), g.n_slopes());
  Eigen::VectorXd s(tel.n_slopes());
  for (double t : {0.0, tel.frame_time(3), -tel.frame_time(2)}) {
    ASSERT_LE(std::abs(t), atm.seam_free_time_s());
    tel.frame(t, s);
    for (int w = 0; w < g.n_wfs(); ++w) {
      const Wfs& wfs = g.wfs()[w];
      double ex = 0.0, ey = 0.0;
      for (int l = 0; l < atm.n_layers(); ++l) {
        const double cone = wfs.star.cone(config.atmosphere.layers[l].altitude_m);
        ex += cone * grad[l][0];
        ey += cone * grad[l][1];
      }
      const Index off = g.wfs_slope_offset(w);
      const int nv = wfs.n_valid();
      for (int k = 0; k < nv; ++k) {
        EXPECT_NEAR(s[off + k], ex, 1e-12 * std::abs(ex)) << "wfs " << w << " t " << t;
        EXPECT_NEAR(s[off + nv + k], ey, 1e-12 * std::abs(ey)) << "wfs " << w << " t " << t;
      }
    }
  }
  // The LGS (20 km) sees the 6 km layer's tilt shrunk by the cone 1 - 6/20.
  EXPECT_TRUE(g.wfs()[2].star.is_lgs());
  tel.frame(0.0, s);
  const Index lgs = g.wfs_slope_offset(2);
  EXPECT_NEAR(s[lgs], grad[0][0] + 0.7 * grad[1][0], 1e-18);
}

// A wind that changes at t_s: the same pattern before, moving with the new wind after, and
// continuous at t_s.
TEST(Atmosphere, AChangedWindMovesThePatternOnFromWhereItWas) {
  const Configuration config = load_configuration("small");
  ScreenOptions so;
  so.min_speed_ms = 20.0;
  const FrozenFlowAtmosphere still(config, 3, so);
  FrozenFlowAtmosphere atm(config, 3, so);
  const double ts = 0.2, nx = -7.5, ny = 11.0;
  atm.change_wind(1, ts, nx, ny);
  const double vx = config.atmosphere.layers[1].wind_x_ms,
               vy = config.atmosphere.layers[1].wind_y_ms;
  for (int k = 0; k < 40; ++k) {
    const double x = 0.1 * k - 2.0, y = 1.5 - 0.07 * k, t = 0.01 * k;
    EXPECT_EQ(atm.opd(0, x, y, t + 0.3), still.opd(0, x, y, t + 0.3));  // layer 0 unchanged
    if (t <= ts) {
      EXPECT_EQ(atm.opd(1, x, y, t), still.opd(1, x, y, t));
    }
    // After: phi(x, t) = phi(x - v' (t - t_s), t_s).
    const double after = ts + t;
    EXPECT_NEAR(atm.opd(1, x, y, after), atm.opd(1, x - nx * t, y - ny * t, ts), 1e-15);
    EXPECT_NEAR(atm.opd(1, x, y, ts), still.opd(1, x - vx * ts, y - vy * ts, 0.0), 1e-15);
  }
  EXPECT_EQ(atm.wind_x_ms(1, ts), vx);
  EXPECT_EQ(atm.wind_x_ms(1, ts + 1e-3), nx);
  EXPECT_EQ(atm.wind_y_ms(1, ts + 1e-3), ny);
  EXPECT_THROW(atm.change_wind(5, ts, 1, 1), std::invalid_argument);
}

TEST(Atmosphere, FrozenFlowTranslatesTheLayers) {
  const Configuration config = load_configuration("small");
  const SystemGeometry& g = config.geometry;
  const FrozenFlowAtmosphere atm(config, 3);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int l = 0; l < atm.n_layers(); ++l) {
    const double vx = config.atmosphere.layers[l].wind_x_ms,
                 vy = config.atmosphere.layers[l].wind_y_ms;
    EXPECT_GT(std::hypot(vx, vy), 1.0);
    for (int k = 0; k < 50; ++k) {
      const double x = u(rng), y = u(rng), t = 0.01 * k;
      EXPECT_DOUBLE_EQ(atm.opd(l, x, y, t), atm.opd(l, x - vx * t, y - vy * t, 0.0));
      // phi(x, t - tau) = phi(x + v tau, t)
      const double tau = 0.03;
      EXPECT_NEAR(atm.opd(l, x, y, t - tau), atm.opd(l, x + vx * tau, y + vy * tau, t), 1e-15);
    }
  }
  // The path sums the layers at the cone-scaled, shifted positions.
  for (const Wfs& w : g.wfs()) {
    const double ax = 0.37, ay = -1.21, t = 0.02;
    double sum = 0.0;
    for (int l = 0; l < atm.n_layers(); ++l) {
      const double h = config.atmosphere.layers[l].altitude_m, c = w.star.cone(h);
      sum +=
          atm.opd(l, ax * c + h * w.star.direction.x_rad, ay * c + h * w.star.direction.y_rad, t);
    }
    EXPECT_DOUBLE_EQ(atm.path(w.star, ax, ay, t), sum);
  }
  // The turbulence moves: the same point at two times differs.
  EXPECT_NE(atm.opd(0, 0.1, 0.2, 0.0), atm.opd(0, 0.1, 0.2, 0.05));
}

TEST(Telemetry, SlopesAreTheTrapezoidalEdgeFormulaOfThePath) {
  const Configuration config = load_configuration("small");
  const SystemGeometry& g = config.geometry;
  const FrozenFlowAtmosphere atm(config, 8);
  const double t = 0.013;
  for (int os : {1, 3}) {
    const ShTelemetry tel(g, atm, os, 1, false);
    Eigen::VectorXd s(tel.n_slopes());
    tel.frame(t, s);
    for (int w = 0; w < g.n_wfs(); ++w) {
      const Wfs& wfs = g.wfs()[w];
      const Grid nodes = wfs.nodes(os);
      const auto phi = [&](int i, int j) { return atm.path(wfs.star, nodes.x(i), nodes.y(j), t); };
      const int nv = wfs.n_valid();
      for (int k = 0; k < nv; ++k) {
        const int I = wfs.valid_index[k] % wfs.n_subap * os;
        const int J = wfs.valid_index[k] / wfs.n_subap * os;
        double sx = 0.0, sy = 0.0;
        for (int q = 0; q <= os; ++q) {
          const double tq = (q == 0 || q == os) ? 0.5 / os : 1.0 / os;
          sx += tq * (phi(I + os, J + q) - phi(I, J + q));
          sy += tq * (phi(I + q, J + os) - phi(I + q, J));
        }
        const Index off = g.wfs_slope_offset(w);
        EXPECT_NEAR(s[off + k], sx / wfs.pitch_m, 1e-15);
        EXPECT_NEAR(s[off + nv + k], sy / wfs.pitch_m, 1e-15);
      }
    }
  }
  // Oversampling converges: the average gradient at os = 4 and os = 8 agree much better than
  // os = 1 and os = 8.
  const ShTelemetry t1(g, atm, 1, 1, false), t4(g, atm, 4, 1, false), t8(g, atm, 8, 1, false);
  Eigen::VectorXd s1(g.n_slopes()), s4(g.n_slopes()), s8(g.n_slopes());
  t1.frame(t, s1);
  t4.frame(t, s4);
  t8.frame(t, s8);
  std::printf("|s1 - s8| / |s8| = %.3f, |s4 - s8| / |s8| = %.3f\n", (s1 - s8).norm() / s8.norm(),
              (s4 - s8).norm() / s8.norm());
  EXPECT_LT((s4 - s8).norm(), 0.5 * (s1 - s8).norm());
}

// With a pupil amplitude map the simulated slopes are the engine's weighted gradient
// (operators/sh_gradient.hpp) of the sampled path, at the simulation's oversampling.
TEST(Telemetry, AmplitudeWeightedSlopesAreTheOperatorsOfThePath) {
  const Configuration config =
      load_configuration("small", {test::amplitude_override("wfs_defaults.pupil_amplitude", 4, 3)});
  ASSERT_EQ(config.geometry.wfs()[0].n_subap, 4);
  const SystemGeometry& g = config.geometry;
  const FrozenFlowAtmosphere atm(config, 8);
  const double t = 0.021;
  for (int os : {1, 2, 3}) {
    const ShTelemetry tel(g, atm, os, 1, false);
    Eigen::VectorXd s(tel.n_slopes());
    tel.frame(t, s);
    for (int w = 0; w < g.n_wfs(); ++w) {
      const Wfs& wfs = g.wfs()[w];
      const Grid nodes = wfs.nodes(os);
      Vec<double> phase(nodes.size());
      for (int j = 0; j < nodes.ny; ++j)
        for (int i = 0; i < nodes.nx; ++i)
          phase[j * nodes.nx + i] = atm.path(wfs.star, nodes.x(i), nodes.y(j), t);
      const ShGradient<double> grad(wfs, os);
      Vec<double> expect(grad.rows());
      grad.apply(phase, expect);
      const Vec<double> got = s.segment(g.wfs_slope_offset(w), wfs.n_slopes());
      EXPECT_LE((got - expect).norm(), 1e-12 * expect.norm()) << "os " << os << " wfs " << w;
    }
  }
}

// A simulation whose phase screens would not fit in half the machine's memory (1000 fast
// layers over a long run: 1000 screens of 4096^2) is refused at the key before any screen
// is drawn, rather than dying in the allocator.
TEST(Atmosphere, ScreensBeyondTheMemoryAreRefusedFirst) {
  std::ostringstream layers;
  layers << "atmosphere.layers=[";
  for (int l = 0; l < 1000; ++l)
    layers << (l ? "," : "") << "{altitude_m: " << 10 * l
           << ", cn2_fraction: 0.001, wind_speed_ms: 30, wind_direction_deg: 0}";
  layers << "]";
  const Configuration c = load_configuration(
      "small", {layers.str(), "reconstruction.layers=[{altitude_m: 0, cn2_fraction: 1}]"});
  ScreenOptions so;
  so.duration_s = 1000;
  try {
    const FrozenFlowAtmosphere atm(c, 1, so);
    ADD_FAILURE() << "built";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "atmosphere.layers");
    EXPECT_NE(std::string(e.what()).find("1000 layers whose phase screens need"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(load_configuration("small",
                                  {"atmosphere.layers=[" + std::string(1001 * 0, ' ') + "]"}),
               ConfigError);  // no layer
}

TEST(Telemetry, ScienceSequenceAndFrameTime) {
  const Configuration config = load_configuration("small");
  const SystemGeometry& g = config.geometry;
  const FrozenFlowAtmosphere atm(config, 4);
  const ShTelemetry tel(g, atm, 2, 6);
  EXPECT_DOUBLE_EQ(tel.frame_time(3), 3.0 / g.frame_rate_hz());
  const Grid nodes = g.wfs()[0].nodes(2);
  Eigen::VectorXd p(nodes.size());
  const Direction d{2e-5, -1e-5};
  tel.science_phase(d, 0.02, nodes, p);
  const GuideStar star{d, kInfinity};
  for (int j = 0; j < nodes.ny; ++j)
    for (int i = 0; i < nodes.nx; ++i)
      EXPECT_DOUBLE_EQ(p[j * nodes.nx + i], atm.path(star, nodes.x(i), nodes.y(j), 0.02));
  const std::vector<Eigen::VectorXd> seq = tel.sequence(4);
  ASSERT_EQ(seq.size(), 4u);
  Eigen::VectorXd s(tel.n_slopes());
  for (int k = 0; k < 4; ++k) {
    ASSERT_EQ(seq[k].size(), g.n_slopes());
    tel.frame(tel.frame_time(k), s);
    EXPECT_EQ(seq[k], s);
  }
  EXPECT_NE(seq[0], seq[1]);
  Eigen::VectorXd wrong(3);
  EXPECT_THROW(tel.frame(0.0, wrong), std::invalid_argument);
}

TEST(Telemetry, DeterministicFromSeedsWhateverTheThreadCount) {
  // 32 x 32 subapertures: enough samples per frame for the parallel loop.
  const Configuration config = load_configuration("small", {"wfs_defaults.subapertures=32"});
  const SystemGeometry& g = config.geometry;
  ASSERT_GE(g.wfs()[0].nodes(4).size() * g.n_wfs() * Index(config.atmosphere.layers.size()),
            Index(1) << 16);
  const FrozenFlowAtmosphere a1(config, 21), a2(config, 21), b(config, 22);
  for (int l = 0; l < a1.n_layers(); ++l) EXPECT_EQ(a1.screen(l).opd, a2.screen(l).opd);
  EXPECT_NE(a1.screen(0).opd, b.screen(0).opd);
  const double t = 0.05;
  Eigen::VectorXd s1(g.n_slopes()), s2(g.n_slopes()), s3(g.n_slopes()), s4(g.n_slopes());
  ShTelemetry(g, a1, 4, 100).frame(t, s1);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  ShTelemetry(g, a2, 4, 100).frame(t, s2);
  omp_set_num_threads(threads);
  EXPECT_EQ(s1, s2);
  ShTelemetry(g, a1, 4, 101).frame(t, s3);  // another noise seed
  EXPECT_NE(s1, s3);
  ShTelemetry(g, b, 4, 100).frame(t, s4);  // another atmosphere
  EXPECT_NE(s1, s4);
  // With the same atmosphere, the two noise seeds differ by noise only.
  EXPECT_LT((s1 - s3).cwiseAbs().maxCoeff(), 10.0 * g.wfs()[0].noise.sigma_rad);
}

TEST(Telemetry, NoiseRmsMatchesSigmaPerWfs) {
  const Configuration config = load_configuration("small", {"wfs.2.noise.sigma_rad=3e-7"});
  const SystemGeometry& g = config.geometry;
  const FrozenFlowAtmosphere atm(config, 2);
  const ShTelemetry noisy(g, atm, 2, 77, true), clean(g, atm, 2, 77, false);
  const int n_frames = 600;
  std::vector<double> sum(g.n_wfs(), 0.0), sum2(g.n_wfs(), 0.0), count(g.n_wfs(), 0.0);
  double lag = 0.0, lag_norm = 0.0;
  Eigen::VectorXd a(g.n_slopes()), c(g.n_slopes()), prev(g.n_slopes());
  for (int k = 0; k < n_frames; ++k) {
    const double t = noisy.frame_time(k);
    noisy.frame(t, a);
    clean.frame(t, c);
    const Eigen::VectorXd e = a - c;
    for (int w = 0; w < g.n_wfs(); ++w) {
      const auto seg = e.segment(g.wfs_slope_offset(w), g.wfs()[w].n_slopes());
      sum[w] += seg.sum();
      sum2[w] += seg.squaredNorm();
      count[w] += double(seg.size());
    }
    if (k > 0) {
      lag += e.dot(prev);
      lag_norm += e.norm() * prev.norm();
    }
    prev = e;
  }
  for (int w = 0; w < g.n_wfs(); ++w) {
    const double sigma = g.wfs()[w].noise.sigma_rad;
    const double rms = std::sqrt(sum2[w] / count[w]);
    const double mean = sum[w] / count[w];
    std::printf("wfs %d: noise rms / sigma = %.4f over %.0f slopes (1-sigma %.4f), "
                "mean / sigma = %+.4f\n",
                w, rms / sigma, count[w], 1.0 / std::sqrt(2.0 * count[w]), mean / sigma);
    EXPECT_NEAR(rms / sigma, 1.0, 0.03);
    EXPECT_LT(std::abs(mean), 4.0 * sigma / std::sqrt(count[w]));
  }
  EXPECT_NEAR(g.wfs()[2].noise.sigma_rad, 3e-7, 1e-20);
  // Successive frames carry independent noise.
  std::printf("frame-to-frame noise correlation %.4f\n", lag / lag_norm);
  EXPECT_LT(std::abs(lag / lag_norm), 0.03);
}

// Elongated LGS spots: the noise of each subaperture, whitened by the Cholesky factor of its
// predicted covariance (core/spot.hpp), is white with unit variance, for both draws: the
// Gaussian one from the covariances, and the centroider on Poisson spot images, which checks
// the first-order covariance against what it models (with a window that clips the longest
// spots to about 90% of their light, so the truncation is part of the check).
void expect_whitened_noise(NoiseDraw draw, int n_frames, double tolerance) {
  const Configuration config = load_configuration(
      "small", {"wfs_defaults.noise={photons: 700, read_noise_e: 1, window_pixels: 10}",
                "wfs.2.noise={photons: 700, read_noise_e: 1, window_pixels: 6, elongation: "
                "{sodium_altitude_km: 20, sodium_half_width_km: 1, launch_x_m: 1.5, "
                "launch_y_m: 1.5}}"});
  const SystemGeometry& g = config.geometry;
  const Wfs& lgs = g.wfs()[2];
  ASSERT_TRUE(lgs.elongated());
  const FrozenFlowAtmosphere atm(config, 2);
  const ShTelemetry noisy(g, atm, 2, 91, true, draw), clean(g, atm, 2, 91, false);
  const int nv = lgs.n_valid();
  double least = 1.0;  // the least fraction of a spot's light its window holds
  for (int sub = 0; sub < nv; ++sub) {
    const SpotImage img = spot_image(lgs.noise, lgs.subap_x(sub), lgs.subap_y(sub));
    double held = 0.0;
    for (double count : img.counts) held += count;
    least = std::min(least, held / img.photons);
  }
  std::printf("the windows hold %.3f or more of their spots' light\n", least);
  EXPECT_LT(least, 0.95);
  double s11 = 0.0, s12 = 0.0, s22 = 0.0, m1 = 0.0, m2 = 0.0, raw_xy = 0.0, n = 0.0;
  Eigen::VectorXd a(g.n_slopes()), c(g.n_slopes());
  for (int k = 0; k < n_frames; ++k) {
    const double t = noisy.frame_time(k);
    noisy.frame(t, a);
    clean.frame(t, c);
    const Eigen::VectorXd e = a - c;
    const Index off = g.wfs_slope_offset(2);
    for (int sub = 0; sub < nv; ++sub) {
      const SlopeCovariance cov = lgs.covariance(sub);
      const double l11 = std::sqrt(cov.xx), l21 = cov.xy / l11;
      const double l22 = std::sqrt(cov.yy - l21 * l21);
      const double ex = e[off + sub], ey = e[off + nv + sub];
      const double z1 = ex / l11, z2 = (ey - l21 * z1) / l22;
      s11 += z1 * z1;
      s12 += z1 * z2;
      s22 += z2 * z2;
      m1 += z1;
      m2 += z2;
      raw_xy += ex * ey / std::sqrt(cov.xx * cov.yy);
      n += 1.0;
    }
  }
  std::printf("%s draw: whitened variances %.4f %.4f, correlation %+.4f, means %+.4f %+.4f "
              "over %.0f subaperture frames; raw x-y correlation %+.4f\n",
              to_string(draw), s11 / n, s22 / n, s12 / n, m1 / n, m2 / n, n, raw_xy / n);
  EXPECT_NEAR(s11 / n, 1.0, tolerance);
  EXPECT_NEAR(s22 / n, 1.0, tolerance);
  EXPECT_NEAR(s12 / n, 0.0, tolerance);
  EXPECT_LT(std::abs(m1 / n), 5.0 / std::sqrt(n));
  EXPECT_LT(std::abs(m2 / n), 5.0 / std::sqrt(n));
  // The noise is correlated across x and y before whitening (the spots lie along neither).
  EXPECT_GT(std::abs(raw_xy / n), 0.1);
}

TEST(Telemetry, ElongatedGaussianNoiseHasTheSubaperturesCovariances) {
  expect_whitened_noise(NoiseDraw::kGaussian, 2000, 0.03);
}

TEST(Telemetry, CentroiderOnSpotImagesHasTheFirstOrderCovariances) {
  expect_whitened_noise(NoiseDraw::kPixels, 2000, 0.04);
}

TEST(Telemetry, PixelDrawNeedsADetectorModel) {
  const Configuration config = load_configuration("small");
  const FrozenFlowAtmosphere atm(config, 2);
  try {
    const ShTelemetry t(config.geometry, atm, 2, 1, true, NoiseDraw::kPixels);
    ADD_FAILURE() << "accepted a WFS with sigma_rad only";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("wfs[0].noise has no detector model"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(parse_noise_draw("pixels"), NoiseDraw::kPixels);
  EXPECT_THROW((void)parse_noise_draw("poisson"), std::invalid_argument);
}

TEST(Atmosphere, ScreenLayoutFollowsTheDocumentedRule) {
  // The paper's wide ELT case: spacing pitch / 4, at least twice the footprint, small memory.
  const Configuration config = load_configuration("elt_8lgs_wide");
  const SystemGeometry& g = config.geometry;
  const std::vector<ScreenLayout> plan = plan_screens(config.atmosphere, g);
  ASSERT_EQ(plan.size(), config.atmosphere.layers.size());
  std::size_t bytes = 0;
  for (std::size_t l = 0; l < plan.size(); ++l) {
    const ScreenLayout& s = plan[l];
    std::printf("elt_8lgs_wide layer %zu (h = %5.0f m): %4d^2 nodes, dx %.3f m, footprint %.1f m\n",
                l, config.atmosphere.layers[l].altitude_m, s.n, s.dx,
                std::max(s.extent_x, s.extent_y));
    EXPECT_DOUBLE_EQ(s.dx, 0.125);
    EXPECT_GE(s.n * s.dx, 2.0 * std::max(s.extent_x, s.extent_y));
    EXPECT_LT(s.n * s.dx, 2.2 * std::max(s.extent_x, s.extent_y) + 8 * s.dx);
    bytes += std::size_t(s.n) * s.n * sizeof(double);
  }
  std::printf("elt_8lgs_wide screens: %.1f MB\n", double(bytes) / 1e6);
  EXPECT_LT(bytes, std::size_t(300) << 20);
  // Long seam-free sequences need larger screens; past 2048^2 the spacing doubles.
  ScreenOptions long_run;
  long_run.duration_s = 10.0;
  for (const ScreenLayout& s : plan_screens(config.atmosphere, g, long_run)) {
    EXPECT_DOUBLE_EQ(s.dx, 0.25);
    EXPECT_LE(s.n, long_run.max_size);
  }
  // The small case with a 1 s requirement is seam-free for 1 s.
  const Configuration small = load_configuration("small");
  ScreenOptions one_second;
  one_second.duration_s = 1.0;
  EXPECT_GE(FrozenFlowAtmosphere(small, 1, one_second).seam_free_time_s(), 1.0 - 0.25 / 5.0);
}

}  // namespace
}  // namespace tomo::sim
