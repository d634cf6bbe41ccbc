// The analytic tomographic error (tools/analytic/analytic.hpp, paper Eq. 2C-1) on small cases: the
// von Karman covariance against its Kolmogorov limit and its spectrum, the fast trace
// evaluation against Eq. 2C-1 written out densely, a Monte Carlo estimate with the engine's
// PCG, the dense reconstructor against PCG, an on-axis NGS that sees everything but waffle,
// the orderings multi <= single and exact prior <= Laplacian, and the refusal of a
// configuration too large for dense matrices.
#include "tools/analytic/analytic.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <boost/math/special_functions/gamma.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/config.hpp"
#include "core/turbulence.hpp"
#include "engine/pcg_solver.hpp"
#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"
#include "preconditioners/jacobi.hpp"
#include "sim/phase_screen.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// One thread for the preconditioner: these systems are tiny, OpenMP regions only cost.
const FourierOptions kSerial = [] {
  FourierOptions f;
  f.threads = 1;
  return f;
}();

constexpr double kOpd = kR0Wavelength / (2.0 * kPi);  // radians at 500 nm -> metres

// The test geometry (two NGS, one LGS at 20 km, two layers with wind, one past step), with
// 6x6 subapertures so that the pupil holds a few tens of nodes.
SystemGeometry small_case(std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"wfs_defaults.subapertures=6"};
  o.insert(o.end(), extra.begin(), extra.end());
  return test::small_geometry(o);
}

// One on-axis NGS, one ground layer, no wind, (almost) no noise: 8 m, 16x16 subapertures.
const char* kOnAxisYaml = R"(
name: on_axis
telescope: {diameter_m: 8.0, central_obstruction_m: 0.0}
frame_rate_hz: 100
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0, cn2_fraction: 1.0}
wfs_defaults:
  subapertures: 16
  noise: {sigma_rad: 1.0e-10}
wfs:
  - {x_arcsec: 0, y_arcsec: 0}
)";

double rel(double a, double b) { return std::abs(a - b) / std::abs(b); }

TEST(VonKarman, ConstantAndKolmogorovLimit) {
  EXPECT_NEAR(von_karman_covariance_constant(), 0.08583, 1e-5);
  const double r0 = 0.156, l0 = 30.0;
  // C(0) = (lambda0/2pi)^2 c Gamma(5/6) / 2^(1/6) (L0/r0)^(5/3)
  const double c0 = von_karman_covariance(0.0, r0, l0, 1.0);
  EXPECT_NEAR(c0 / (kOpd * kOpd * 0.08583 * boost::math::tgamma(5.0 / 6.0) /
                    std::pow(2.0, 1.0 / 6.0) * std::pow(l0 / r0, 5.0 / 3.0)),
              1.0, 1e-4);
  // C(0) is the integral of the spectrum 0.023 r0^-5/3 (f^2 + L0^-2)^(-11/6):
  // 2 pi 0.023 (3/5) (L0/r0)^(5/3) (0.023 being the rounded 0.02289).
  EXPECT_NEAR(c0 / (kOpd * kOpd * 2.0 * kPi * 0.023 * 0.6 * std::pow(l0 / r0, 5.0 / 3.0)), 1.0,
              1e-2);
  // D(r) = 2 (C(0) - C(r)) -> 6.88 (r/r0)^(5/3) for r << L0; the first outer-scale correction
  // is -0.805 u^(1/3) relative (u = 2 pi r / L0), which the comparison takes out.
  for (double r : {1e-4, 1e-3}) {
    const double d = 2.0 * (c0 - von_karman_covariance(r, r0, l0, 1.0)) / (kOpd * kOpd);
    const double u = 2.0 * kPi * r / l0;
    const double kolmogorov = 6.88 * std::pow(r / r0, 5.0 / 3.0);
    EXPECT_NEAR(d / kolmogorov / (1.0 - 0.805 * std::cbrt(u)), 6.8839 / 6.88, 2e-3) << r;
  }
  // Linear in the Cn2 fraction.
  EXPECT_NEAR(von_karman_covariance(2.0, r0, l0, 0.25) / von_karman_covariance(2.0, r0, l0, 1.0),
              0.25, 1e-14);
}

TEST(Analytic, PttRemovalIsAProjectionKillingPistonTipTilt) {
  const SystemGeometry g = small_case();
  const ApertureNodes nodes = aperture_nodes(g);
  ASSERT_GT(nodes.size(), 10);
  const Mat<double> t = ptt_removal(nodes);
  EXPECT_LE((t * t - t).norm(), 1e-12 * t.norm());
  Vec<double> piston = Vec<double>::Ones(nodes.size()), tip(nodes.size());
  for (Index k = 0; k < nodes.size(); ++k)
    tip[k] = 0.3 + nodes.grid.x(static_cast<int>(nodes.inside[k] % nodes.grid.nx));
  EXPECT_LE((t * piston).norm(), 1e-12 * piston.norm());
  EXPECT_LE((t * tip).norm(), 1e-12 * tip.norm());
  // Every kept node lies in the annulus (4 m, 0.6 m obstruction).
  for (Index p : nodes.inside) {
    const double r = std::hypot(nodes.grid.x(static_cast<int>(p % nodes.grid.nx)),
                                nodes.grid.y(static_cast<int>(p / nodes.grid.nx)));
    EXPECT_LE(r, 2.0 + 1e-9);
    EXPECT_GE(r, 0.3 - 1e-9);
  }
}

// The trace evaluation (Y = A^-1 B^T, I - E M = A^-1 R) against Eq. 2C-1 written out with the
// dense E, M, Sigma_phi and C_n.
TEST(Analytic, TracesMatchEquation2C1WrittenOutDensely) {
  const SystemGeometry g = small_case();
  const AnalyticResult r = analytic_error(g);
  const LayerBlocks cov = layer_covariance(g);
  const LayerBlocks inv = inverse(cov);
  const Mat<double> sigma = cov.to_dense();
  const Mat<double> b = science_operator(g, g.science()[0]);
  const double n_nodes = double(b.rows());
  EXPECT_NEAR((b * sigma * b.transpose()).trace() / n_nodes, r.uncorrected_m2[0],
              1e-10 * r.uncorrected_m2[0]);
  for (int multi = 0; multi < 2; ++multi) {
    const SystemGeometry gm = multi ? g : single_step_geometry(g);
    const Mat<double> m = dense_forward_model(gm);
    const Vec<double> cn = noise_variances(gm);
    for (Prior prior : {Prior::kLaplacian, Prior::kExactPrior}) {
      const Mat<double> e = dense_reconstructor(gm, prior, &inv);
      const Mat<double> i_em = Mat<double>::Identity(e.rows(), e.rows()) - e * m;
      const Mat<double> bi = b * i_em;
      const Mat<double> be = b * e;
      const double geo = (bi * sigma * bi.transpose()).trace() / n_nodes;
      const double noise = (be * cn.asDiagonal() * be.transpose()).trace() / n_nodes;
      const TomographicError& fast = prior == Prior::kLaplacian
                                         ? (multi ? *r.laplacian_multi : *r.laplacian_single)
                                         : (multi ? *r.exact_multi : *r.exact_single);
      EXPECT_LT(rel(fast.geo_m2[0], geo), 1e-8) << multi << " " << to_string(prior);
      EXPECT_LT(rel(fast.noise_m2[0], noise), 1e-8) << multi << " " << to_string(prior);
    }
  }
}

// The dense reconstructor applied to slopes is the engine's PCG solution.
TEST(Analytic, DenseReconstructorEqualsPcgSolution) {
  const SystemGeometry g = small_case();
  for (int multi = 0; multi < 2; ++multi) {
    const SystemGeometry gm = multi ? g : single_step_geometry(g);
    const NormalOperator<double> a(gm, 1);
    Vec<double> x = test::random_vector<double>(a.cols(), 5) * 1e-7;
    Vec<double> s(a.model().rows());
    a.model().apply(x, s);
    s += test::random_vector<double>(s.size(), 7) * 1e-7;
    const Vec<double> dense = dense_reconstructor(gm, Prior::kLaplacian) * s;
    Vec<double> rhs(a.cols()), sol = Vec<double>::Zero(a.cols());
    a.rhs(s, rhs);
    PcgWorkspace<double> ws(a.cols());
    PcgOptions o;
    // 1e-14 is this case's floor: on the multi-step case the residual bottoms out near 800
    // iterations (4e-15 in a Release build, 1.7e-14 in a Debug one, which then never meets
    // 1e-14) and then drifts back up. 1e-12 still catches the 1e-6 stall of an unsymmetric
    // M^-1 (docs/solver.md).
    o.rel_tolerance = 1e-12;
    o.max_iterations = 5000;
    const FourierPreconditioner<double> fd(gm, kSerial);
    const PcgSummary sum = solve_pcg(a, fd, rhs, sol, ws, o);
    EXPECT_EQ(sum.status, PcgStatus::kConverged)
        << "multi " << multi << ": relative residual " << sum.rel_residual << " after "
        << sum.iterations << " iterations";
    EXPECT_LE((sol - dense).norm(), 1e-8 * dense.norm())
        << "multi " << multi << ", " << sum.iterations << " iterations";
  }
}

// Monte Carlo: phase draws x ~ N(0, Sigma_phi) (Cholesky factor per layer), noisy stacked
// slopes s = M x + n, the engine's PCG (Jacobi preconditioner, tolerance mode), residual
// variance after PTT removal in the science direction; the mean over the draws must agree with
// Eq. 2C-1 within the statistical error. The geometric and noise parts are checked separately
// with the dense reconstructor on the same draws, and the exact prior's total too.
TEST(Analytic, FormulaAgreesWithMonteCarlo) {
  const auto start = std::chrono::steady_clock::now();
  const SystemGeometry g = small_case();
  const AnalyticResult r = analytic_error(g);
  const LayerBlocks cov = layer_covariance(g);
  std::vector<Mat<double>> chol;
  for (const Mat<double>& c : cov.blocks) chol.push_back(Eigen::LLT<Mat<double>>(c).matrixL());
  const Mat<double> b = science_operator(g, g.science()[0]);
  const double n_nodes = double(b.rows());
  const NormalOperator<double> a(g, 1);
  // Jacobi: on a case this small the Fourier model does not hold and needs twice the
  // iterations (about 600 against 300 for 1e-10).
  const JacobiPreconditioner<double> jacobi(g, a);
  const Mat<double> e = dense_reconstructor(g, Prior::kLaplacian);
  const LayerBlocks inv = inverse(cov);
  const Mat<double> e_exact = dense_reconstructor(g, Prior::kExactPrior, &inv);
  const Vec<double> sigma = noise_variances(g).cwiseSqrt();
  sim::NormalGenerator normal(20240601);

  constexpr int kDraws = 400;
  Vec<double> total(kDraws), geo(kDraws), noise(kDraws), exact(kDraws);
  Vec<double> x(a.cols()), z, n(a.model().rows()), mx(a.model().rows()), rhs(a.cols());
  PcgWorkspace<double> ws(a.cols());
  PcgOptions o;
  o.rel_tolerance = 1e-10;
  o.max_iterations = 2000;
  int iterations = 0;
  for (int d = 0; d < kDraws; ++d) {
    for (std::size_t l = 0; l < chol.size(); ++l) {
      z.resize(chol[l].rows());
      for (Index i = 0; i < z.size(); ++i) z[i] = normal();
      x.segment(cov.offsets[l], z.size()) = chol[l] * z;
    }
    for (Index i = 0; i < n.size(); ++i) n[i] = sigma[i] * normal();
    a.model().apply(x, mx);
    const Vec<double> s = mx + n;
    a.rhs(s, rhs);
    Vec<double> xhat = Vec<double>::Zero(a.cols());
    const PcgSummary sum = solve_pcg(a, jacobi, rhs, xhat, ws, o);
    ASSERT_EQ(sum.status, PcgStatus::kConverged);
    iterations += sum.iterations;
    total[d] = (b * (x - xhat)).squaredNorm() / n_nodes;
    geo[d] = (b * (x - e * mx)).squaredNorm() / n_nodes;
    noise[d] = (b * (e * n)).squaredNorm() / n_nodes;
    exact[d] = (b * (x - e_exact * s)).squaredNorm() / n_nodes;
  }
  auto check = [&](const Vec<double>& v, double expected, const char* what) {
    const double mean = v.mean();
    const double se = std::sqrt((v.array() - mean).square().sum() / (kDraws - 1) / kDraws);
    EXPECT_LT(se, 0.1 * expected) << what;  // the comparison means something
    EXPECT_LT(std::abs(mean - expected), 4.0 * se)
        << what << ": Monte Carlo " << std::sqrt(mean) * 1e9 << " nm, formula "
        << std::sqrt(expected) * 1e9 << " nm";
    std::printf("  %-22s formula %7.2f nm  Monte Carlo %7.2f nm  (standard error %.1f%% of "
                "the variance)\n",
                what, std::sqrt(expected) * 1e9, std::sqrt(mean) * 1e9, 100.0 * se / expected);
  };
  check(total, r.laplacian_multi->tomo_m2(0), "tomo (PCG)");
  check(geo, r.laplacian_multi->geo_m2[0], "geo (dense E)");
  check(noise, r.laplacian_multi->noise_m2[0], "noise (dense E)");
  check(exact, r.exact_multi->tomo_m2(0), "tomo, exact prior");
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("  %d draws in %.2f s, %.1f PCG iterations per draw\n", kDraws, seconds,
              double(iterations) / kDraws);
}

// An on-axis NGS on one ground layer with (almost) no noise sees everything on the grid but
// what the Fried geometry cannot: piston (removed anyway) and waffle.
TEST(Analytic, OnAxisNgsLeavesOnlyTheUnseenModes) {
  const SystemGeometry g = parse_config(kOnAxisYaml);
  const AnalyticResult r = analytic_error(g);
  const double uncorrected = std::sqrt(r.uncorrected_m2[0]);
  for (int exact = 0; exact < 2; ++exact) {
    const TomographicError& e = exact ? *r.exact_single : *r.laplacian_single;
    const double ratio = std::sqrt(e.geo_m2[0]) / uncorrected;
    std::printf("  %s: sigma_geo %.3f nm, sigma_noise %.4f nm, uncorrected (PTT removed) "
                "%.1f nm, ratio %.4f\n",
                exact ? "exact prior" : "laplacian  ", std::sqrt(e.geo_m2[0]) * 1e9,
                std::sqrt(e.noise_m2[0]) * 1e9, uncorrected * 1e9, ratio);
    EXPECT_LT(ratio, 0.05);
    EXPECT_LT(e.noise_m2[0], 0.01 * e.geo_m2[0]);  // the noise term is negligible
  }
}

// More data cannot hurt the MMSE estimate, and the exact prior is the MMSE estimate.
TEST(Analytic, MultiStepAndExactPriorNeverWorse) {
  for (const auto& extra : std::vector<std::vector<std::string>>{
           {}, {"time_offsets.dt_s=[0.02, 0.05]"}, {"wfs.2.range_m=15000"}}) {
    const SystemGeometry g = small_case(extra);
    const AnalyticResult r = analytic_error(g);
    const double slack = 1e-9;
    EXPECT_LE(r.exact_multi->tomo_m2(0), r.exact_single->tomo_m2(0) * (1 + slack));
    EXPECT_LE(r.laplacian_multi->tomo_m2(0), r.laplacian_single->tomo_m2(0) * (1 + slack));
    EXPECT_LE(r.exact_single->tomo_m2(0), r.laplacian_single->tomo_m2(0) * (1 + slack));
    EXPECT_LE(r.exact_multi->tomo_m2(0), r.laplacian_multi->tomo_m2(0) * (1 + slack));
    std::printf("  single %.2f / multi %.2f nm (laplacian), single %.2f / multi %.2f nm "
                "(exact)\n",
                std::sqrt(r.laplacian_single->tomo_m2(0)) * 1e9,
                std::sqrt(r.laplacian_multi->tomo_m2(0)) * 1e9,
                std::sqrt(r.exact_single->tomo_m2(0)) * 1e9,
                std::sqrt(r.exact_multi->tomo_m2(0)) * 1e9);
  }
  // Without past offsets, multi is single.
  const AnalyticResult r = analytic_error(small_case({"time_offsets.dt_s=[]"}));
  EXPECT_EQ(r.laplacian_multi->tomo_m2(0), r.laplacian_single->tomo_m2(0));
}

TEST(Analytic, SeveralDirectionsAreEvaluatedIndependently) {
  const SystemGeometry g = small_case({"science=[{x_arcsec: 0}, {x_arcsec: 15, y_arcsec: 5}]"});
  const AnalyticResult both = analytic_error(g);
  const AnalyticResult one = analytic_error(small_case({"science=[{x_arcsec: 15, y_arcsec: 5}]"}));
  ASSERT_EQ(both.laplacian_multi->geo_m2.size(), 2u);
  // The grids differ slightly (the science footprints enter their size), so not bit-equal.
  EXPECT_NEAR(both.laplacian_multi->tomo_m2(1), one.laplacian_multi->tomo_m2(0),
              0.02 * one.laplacian_multi->tomo_m2(0));
  EXPECT_NE(both.laplacian_multi->tomo_m2(0), both.laplacian_multi->tomo_m2(1));
}

TEST(Analytic, RefusesConfigurationsTooLargeForDenseMatrices) {
  // A given limit: the small case needs more than 1 kB.
  const SystemGeometry g = small_case();
  AnalyticOptions o;
  o.memory_limit_bytes = 1000;
  try {
    analytic_error(g, o);
    ADD_FAILURE() << "no refusal";
  } catch (const DenseSizeError& e) {
    EXPECT_EQ(e.needed_bytes(), analytic_memory_bytes(g, o));
    EXPECT_EQ(e.available_bytes(), 1000u);
    EXPECT_NE(std::string(e.what()).find("n_unknowns = " + std::to_string(g.n_unknowns())),
              std::string::npos)
        << e.what();
  }
  // The ELT case on a 0.25 m grid: n^2 doubles are hundreds of GB, refused on any machine.
  const SystemGeometry elt = load_config("elt_8lgs_ring300");
  const double n = double(elt.n_unknowns());
  EXPECT_GE(double(analytic_memory_bytes(elt)), 8.0 * n * n);
  try {
    check_analytic_memory(elt);
    ADD_FAILURE() << "no refusal";
  } catch (const DenseSizeError& e) {
    EXPECT_GT(e.needed_bytes(), e.available_bytes());
    EXPECT_NE(std::string(e.what()).find("GiB"), std::string::npos);
    std::printf("  %s\n", e.what());
  }
}

}  // namespace
}  // namespace tomo
