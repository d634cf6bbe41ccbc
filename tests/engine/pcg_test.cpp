// PCG against dense Cholesky solutions on small cases (NGS and LGS, single and multi
// time-step with wind shifts, one and two grid points per subaperture), checked-in
// reference solutions, warm starts and breakdown reporting.
#include "engine/pcg_solver.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <string>

#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"
#include "preconditioners/identity.hpp"
#include "preconditioners/jacobi.hpp"
#include "preconditioners/two_level.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

struct Case {
  std::string name;
  std::vector<std::string> overrides;
};

std::vector<Case> cases() {
  return {{"multi", {}},
          {"single", {"time_offsets.dt_s=[]"}},
          {"multi_os2", {"reconstruction.oversampling=2"}},
          {"lgs_only_multi2",
           {"wfs.0.range_m=15000", "wfs.1.range_m=25000", "time_offsets.dt_s=[0.02, 0.05]"}},
          {"cone_coordinates", test::kConeCoordinates}};
}

// Deterministic stacked slopes: the model applied to a smooth pattern plus a fixed
// pseudo-random perturbation (seeded), so that the references do not depend on a simulator.
Vec<double> test_slopes(const NormalOperator<double>& a) {
  Vec<double> x = test::random_vector<double>(a.cols(), 17) * 1e-7;
  Vec<double> s(a.model().rows());
  a.model().apply(x, s);
  s += test::random_vector<double>(s.size(), 23) * 1e-8;
  return s;
}

class PcgDense : public ::testing::TestWithParam<Case> {};

TEST_P(PcgDense, ToleranceModeMatchesDenseCholesky) {
  const SystemGeometry g = test::small_geometry(GetParam().overrides);
  const NormalOperator<double> a(g, 2);
  const Vec<double> s = test_slopes(a);
  Vec<double> b(a.cols());
  a.rhs(s, b);
  const Vec<double> dense = to_dense(a).llt().solve(b);
  for (int which = 0; which < 5; ++which) {
    PcgWorkspace<double> ws(a.cols());
    Vec<double> x = Vec<double>::Zero(a.cols());
    PcgOptions o;
    o.rel_tolerance = 1e-13;
    o.max_iterations = 5000;
    PcgSummary sum;
    if (which == 0) sum = solve_pcg(a, IdentityPreconditioner<double>(a.cols()), b, x, ws, o);
    if (which == 1) sum = solve_pcg(a, JacobiPreconditioner<double>(g, a), b, x, ws, o);
    if (which == 2) sum = solve_pcg(a, FourierPreconditioner<double>(g), b, x, ws, o);
    // in float: M^-1 is linear only to float rounding, the solution is still the double one
    if (which == 3) sum = solve_pcg(a, FourierPreconditionerInFloat(g), b, x, ws, o);
    if (which == 4) sum = solve_pcg(a, TwoLevelPreconditioner<double>(g, a, 3), b, x, ws, o);
    EXPECT_EQ(sum.status, PcgStatus::kConverged) << which;
    EXPECT_LE((x - dense).norm(), 1e-8 * dense.norm())
        << GetParam().name << " preconditioner " << which << " iterations " << sum.iterations;
  }
}

// Reference solutions in tests/data: regenerate with TOMO_WRITE_REFERENCES=1 (see
// docs/solver.md); a change of behaviour shows up as a failed comparison.
TEST_P(PcgDense, MatchesCheckedInReference) {
  const SystemGeometry g = test::small_geometry(GetParam().overrides);
  const NormalOperator<double> a(g, 2);
  const Vec<double> s = test_slopes(a);
  Vec<double> b(a.cols()), x = Vec<double>::Zero(a.cols());
  a.rhs(s, b);
  PcgWorkspace<double> ws(a.cols());
  PcgOptions o;
  o.rel_tolerance = 1e-12;
  o.max_iterations = 5000;
  const PcgSummary sum = solve_pcg(a, FourierPreconditioner<double>(g), b, x, ws, o);
  ASSERT_EQ(sum.status, PcgStatus::kConverged)
      << to_string(sum.status) << " after " << sum.iterations << " iterations";
  const char* src = std::getenv("TOMO_SOURCE_DIR");
  ASSERT_NE(src, nullptr);
  const std::string path = std::string(src) + "/tests/data/pcg_" + GetParam().name + ".txt";
  if (std::getenv("TOMO_WRITE_REFERENCES") != nullptr) {
    std::ofstream out(path);
    out << std::setprecision(17);
    for (Index i = 0; i < x.size(); ++i) out << x[i] << "\n";
  }
  std::ifstream in(path);
  ASSERT_TRUE(in) << "missing reference " << path;
  Vec<double> ref(x.size());
  Index n = 0;
  for (double v; in >> v && n < ref.size();) ref[n++] = v;
  ASSERT_EQ(n, x.size()) << "reference length";
  EXPECT_LE((x - ref).norm(), 1e-8 * ref.norm());
}

INSTANTIATE_TEST_SUITE_P(Cases, PcgDense, ::testing::ValuesIn(cases()),
                         [](const auto& param_info) { return param_info.param.name; });

// On the small test geometry the grids are a few nodes wide, mostly edge and outside the
// footprints, and the Fourier model does not hold; RAVEN's 10x10 system is the smallest
// preset where it does.
TEST(Pcg, FourierNeedsFewerIterationsThanJacobiAndCg) {  // 3 layers, 3 NGS + 1 LGS, 2 steps
  const SystemGeometry g = load_config("raven");
  const NormalOperator<double> a(g, 2);
  const Vec<double> s = test_slopes(a);
  Vec<double> b(a.cols());
  a.rhs(s, b);
  PcgOptions o;
  o.rel_tolerance = 1e-4;
  o.max_iterations = 2000;
  auto iterations = [&](const auto& m) {
    PcgWorkspace<double> ws(a.cols());
    Vec<double> x = Vec<double>::Zero(a.cols());
    return solve_pcg(a, m, b, x, ws, o).iterations;
  };
  const int none = iterations(IdentityPreconditioner<double>(a.cols()));
  const int jacobi = iterations(JacobiPreconditioner<double>(g, a));
  const int fd = iterations(FourierPreconditioner<double>(g));
  EXPECT_LT(fd, jacobi);
  EXPECT_LT(fd, none);
  // In float, with the unit factors in half precision (FourierPreconditioner<float>::Factor):
  // at most a tenth more iterations than in double
  // (118 against 115 when this was written; a scrambled factor layout would lose the 3 layers'
  // coupling and need about as many as Jacobi).
  const NormalOperator<float> af(g, 2);
  Vec<float> bf(af.cols());
  af.rhs(s.cast<float>(), bf);
  PcgWorkspace<float> wsf(af.cols());
  Vec<float> xf = Vec<float>::Zero(af.cols());
  const int fd_float = solve_pcg(af, FourierPreconditioner<float>(g), bf, xf, wsf, o).iterations;
  EXPECT_LE(fd_float, fd + fd / 10);
  // Double PCG with that float preconditioner: the same bound.
  const int fd_in_float = iterations(FourierPreconditionerInFloat(g));
  EXPECT_LE(fd_in_float, fd + fd / 10);
}

TEST(Pcg, WarmStartFromTheSolutionNeedsNoIteration) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 2);
  Vec<double> b(a.cols());
  a.rhs(test_slopes(a), b);
  const Vec<double> dense = to_dense(a).llt().solve(b);
  Vec<double> x = dense;
  PcgWorkspace<double> ws(a.cols());
  PcgOptions o;
  o.rel_tolerance = 1e-8;
  const PcgSummary sum = solve_pcg(a, FourierPreconditioner<double>(g), b, x, ws, o);
  EXPECT_EQ(sum.status, PcgStatus::kConverged);
  EXPECT_EQ(sum.iterations, 0);
}

TEST(Pcg, FixedCountRunsExactlyThatManyIterationsAndIsRepeatable) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<float> a(g, 2);
  const FourierPreconditioner<float> m(g);
  const Vec<float> b = test::random_vector<float>(a.cols(), 5);
  PcgWorkspace<float> ws(a.cols());
  PcgOptions o;
  o.max_iterations = 4;
  Vec<float> x1 = Vec<float>::Zero(a.cols()), x2 = x1;
  const PcgSummary s1 = solve_pcg(a, m, b, x1, ws, o);
  const PcgSummary s2 = solve_pcg(a, m, b, x2, ws, o);
  EXPECT_EQ(s1.iterations, 4);
  EXPECT_EQ(s1.status, PcgStatus::kIterationLimit);
  EXPECT_TRUE(std::isnan(s1.rel_residual));  // no norm computed
  EXPECT_EQ(s2.iterations, 4);
  EXPECT_EQ((x1 - x2).cwiseAbs().maxCoeff(), 0.0f);
}

// solution_in_workspace: the solution is left in ws.x, bit for bit the one written to x
// otherwise, and x keeps the start (fixed count from a nonzero start, tolerance mode, and a
// solve that takes no step: b = 0 from x = 0).
TEST(Pcg, SolutionInWorkspaceLeavesTheStartAndHoldsTheSolution) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 2);
  const FourierPreconditioner<double> m(g);
  const Vec<double> b = test::random_vector<double>(a.cols(), 5);
  const Vec<double> x0 = test::random_vector<double>(a.cols(), 6);
  for (const double tolerance : {0.0, 1e-6}) {
    SCOPED_TRACE(tolerance);
    PcgWorkspace<double> ws(a.cols());
    PcgOptions o;
    o.max_iterations = tolerance > 0 ? 500 : 3;
    o.rel_tolerance = tolerance;
    Vec<double> x_written = x0;
    const PcgSummary written = solve_pcg(a, m, b, x_written, ws, o);
    ASSERT_TRUE(written.ok());
    EXPECT_GT((x_written - x0).norm(), 0.0);
    o.solution_in_workspace = true;
    ws.x.setConstant(7.0);
    Vec<double> x_kept = x0;
    const PcgSummary kept = solve_pcg(a, m, b, x_kept, ws, o);
    EXPECT_EQ(kept.iterations, written.iterations);
    EXPECT_EQ(x_kept, x0);
    EXPECT_EQ(ws.x, x_written);
  }
  // No step: r = b = 0, so z, p and A p are 0 and the loop ends before its first update.
  PcgWorkspace<double> ws(a.cols());
  PcgOptions o;
  o.max_iterations = 3;
  o.solution_in_workspace = true;
  ws.x.setConstant(7.0);
  Vec<double> x = Vec<double>::Zero(a.cols());
  const PcgSummary none = solve_pcg(a, m, Vec<double>::Zero(a.cols()), x, ws, o);
  EXPECT_TRUE(none.ok());
  EXPECT_EQ(none.iterations, 0);
  EXPECT_EQ(ws.x, Vec<double>::Zero(a.cols()));
}

// b_minus_r receives b - r of the residual the solve ends with, bit for bit what a pass after
// the solve would write, and A x up to rounding: fixed count (written by the last update),
// tolerance mode (after the loop), a start already within the tolerance (no step) and b = 0.
TEST(Pcg, BMinusRIsTheResidualsComplementInEveryEnding) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 2);
  const FourierPreconditioner<double> m(g);
  const Vec<double> b = test::random_vector<double>(a.cols(), 10);
  const Vec<double> x0 = test::random_vector<double>(a.cols(), 11) * 1e-3;
  Vec<double> solved = Vec<double>::Zero(a.cols());
  {
    PcgWorkspace<double> ws(a.cols());
    PcgOptions o;
    o.rel_tolerance = 1e-10;
    o.max_iterations = 500;
    ASSERT_TRUE(solve_pcg(a, m, b, solved, ws, o).ok());
  }
  struct Ending {
    const char* name;
    double tolerance;
    int iterations;
    const Vec<double>* start;
    bool zero_b;
  };
  for (const Ending& e :
       {Ending{"fixed count", 0.0, 3, &x0, false}, Ending{"one iteration", 0.0, 1, &x0, false},
        Ending{"tolerance", 1e-6, 500, &x0, false}, Ending{"no step", 1e-6, 500, &solved, false},
        Ending{"b = 0", 1e-6, 500, &x0, true}}) {
    SCOPED_TRACE(e.name);
    const Vec<double> rhs = e.zero_b ? Vec<double>::Zero(a.cols()) : b;
    PcgWorkspace<double> ws(a.cols());
    Vec<double> ax = Vec<double>::Constant(a.cols(), 7.0);
    ws.b_minus_r = &ax;
    PcgOptions o;
    o.rel_tolerance = e.tolerance;
    o.max_iterations = e.iterations;
    Vec<double> x = *e.start;
    const PcgSummary sum = solve_pcg(a, m, rhs, x, ws, o);
    ASSERT_TRUE(sum.ok());
    if (std::string(e.name) == "no step") {
      EXPECT_EQ(sum.iterations, 0);
    }
    Vec<double> ax_true(a.cols());
    a.apply(x, ax_true);
    EXPECT_LE((ax - ax_true).norm(), 1e-9 * (ax_true.norm() + rhs.norm()));
    if (!e.zero_b) {
      const Vec<double> expected = rhs - ws.r;
      EXPECT_EQ(ax, expected);
    } else {
      EXPECT_EQ(ax, Vec<double>::Zero(a.cols()));
    }
  }
}

// A residual handed in by the caller (residual_given) replaces the first A x: the same
// iterates as when the solver computes it, and the given vector is what it starts from.
TEST(Pcg, GivenResidualReplacesTheFirstProduct) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 1);
  const FourierPreconditioner<double> m(g, {.threads = 1});
  const Vec<double> b = test::random_vector<double>(a.cols(), 8);
  const Vec<double> x0 = test::random_vector<double>(a.cols(), 9);
  PcgWorkspace<double> ws(a.cols());
  PcgOptions o;
  o.max_iterations = 3;
  Vec<double> x_own = x0;
  solve_pcg(a, m, b, x_own, ws, o);
  Vec<double> ax(a.cols());
  a.apply(x0, ax);
  ws.r = b - ax;
  o.residual_given = true;
  Vec<double> x_given = x0;
  solve_pcg(a, m, b, x_given, ws, o);
  EXPECT_LE((x_given - x_own).norm(), 1e-12 * x_own.norm());
  // A wrong residual changes the result: the solver did use the given vector.
  ws.r = b;
  Vec<double> x_wrong = x0;
  solve_pcg(a, m, b, x_wrong, ws, o);
  EXPECT_GT((x_wrong - x_own).norm(), 1e-3 * x_own.norm());
}

TEST(Pcg, NonFiniteInputIsReportedAndLeavesTheSolutionIntact) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 2);
  Vec<double> b = test::random_vector<double>(a.cols(), 6);
  b[3] = std::numeric_limits<double>::quiet_NaN();
  Vec<double> x = test::random_vector<double>(a.cols(), 7);
  const Vec<double> before = x;
  PcgWorkspace<double> ws(a.cols());
  for (double tol : {0.0, 1e-6}) {
    PcgOptions o;
    o.rel_tolerance = tol;
    const PcgSummary sum = solve_pcg(a, IdentityPreconditioner<double>(a.cols()), b, x, ws, o);
    EXPECT_EQ(sum.status, PcgStatus::kNonFinite);
    EXPECT_EQ(x, before);
  }
}

// A negative definite "operator" gives p . A p < 0 at the first step.
struct Negated {
  using Scalar = double;
  const NormalOperator<double>* a;
  [[nodiscard]] Index rows() const { return a->rows(); }
  [[nodiscard]] Index cols() const { return a->cols(); }
  void apply(ConstVecView<double> in, VecView<double> out) const noexcept {
    a->apply(in, out);
    out = -out;
  }
  void apply_adjoint(ConstVecView<double> in, VecView<double> out) const noexcept {
    apply(in, out);
  }
};

TEST(Pcg, LossOfPositiveCurvatureIsABreakdown) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 2);
  const Negated neg{&a};
  const Vec<double> b = test::random_vector<double>(a.cols(), 8);
  // From zero and from a previous solution (the reconstructor solves that in place): the
  // caller's x is left as it was.
  for (const Vec<double>& start :
       {Vec<double>(Vec<double>::Zero(a.cols())), test::random_vector<double>(a.cols(), 9)}) {
    Vec<double> x = start;
    PcgWorkspace<double> ws(a.cols());
    const PcgSummary sum = solve_pcg(neg, IdentityPreconditioner<double>(a.cols()), b, x, ws, {});
    EXPECT_EQ(sum.status, PcgStatus::kBreakdown);
    EXPECT_EQ(x, start);
  }
}

}  // namespace
}  // namespace tomo
