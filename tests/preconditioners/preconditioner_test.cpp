// The preconditioner factory: its names, and each kind equal bit for bit to the
// preconditioner it stands for, symmetric positive definite.
#include "preconditioners/preconditioner.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include "operators/linear_operator.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

TEST(PreconditionerNames, ParseWhatToStringWritesAndNothingElse) {
  for (PreconditionerKind k : kPreconditionerKinds)
    EXPECT_EQ(parse_preconditioner(to_string(k)), k);
  EXPECT_EQ(std::string(to_string(PreconditionerKind::kFourier)), "fd");
  EXPECT_EQ(std::string(to_string(PreconditionerKind::kJacobi)), "jacobi");
  EXPECT_EQ(std::string(to_string(PreconditionerKind::kIdentity)), "none");
  EXPECT_EQ(std::string(to_string(PreconditionerKind::kTwoLevel)), "fd-coarse");
  for (const char* bad : {"", "FD", "fd ", "fourier", "identity", "Jacobi", "cg", "fd_coarse"})
    EXPECT_FALSE(parse_preconditioner(bad).has_value()) << "'" << bad << "'";
  // The names of messages and help: every kind, in order, "a, b, c or d".
  std::string names;
  const std::size_t n = std::size(kPreconditionerKinds);
  for (std::size_t i = 0; i < n; ++i)
    names += std::string(i == 0       ? ""
                         : i + 1 == n ? " or "
                                      : ", ") +
             to_string(kPreconditionerKinds[i]);
  EXPECT_EQ(names, kPreconditionerNames);
}

template <class P>
Vec<double> applied(const P& p, const Vec<double>& r) {
  Vec<double> z(r.size());
  p.apply(r, z);
  return z;
}

TEST(Preconditioner, EachKindIsThePreconditionerItNames) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 2);
  const Vec<double> r = test::random_vector<double>(a.cols(), 3);
  const Preconditioner<double> fd(g, a, {.kind = PreconditionerKind::kFourier, .threads = 2});
  const Preconditioner<double> fd_float(
      g, a, {.kind = PreconditionerKind::kFourier, .fourier_in_float = true, .threads = 2});
  const Preconditioner<double> jacobi(g, a, {.kind = PreconditionerKind::kJacobi});
  const Preconditioner<double> none(g, a, {.kind = PreconditionerKind::kIdentity});
  const Preconditioner<double> two(
      g, a, {.kind = PreconditionerKind::kTwoLevel, .coarse_spacing = 3, .threads = 2});
  EXPECT_EQ(two.kind(), PreconditionerKind::kTwoLevel);
  EXPECT_FALSE(two.fourier_in_float());
  EXPECT_EQ(fd.kind(), PreconditionerKind::kFourier);
  EXPECT_FALSE(fd.fourier_in_float());
  EXPECT_TRUE(fd_float.fourier_in_float());
  EXPECT_EQ(jacobi.kind(), PreconditionerKind::kJacobi);
  EXPECT_FALSE(jacobi.fourier_in_float());
  EXPECT_EQ(none.kind(), PreconditionerKind::kIdentity);

  const FourierPreconditioner<double> fd_direct(g, {.threads = 2});
  const FourierPreconditionerInFloat fd_float_direct(g, {.threads = 2});
  const JacobiPreconditioner<double> jacobi_direct(g, a);
  const TwoLevelPreconditioner<double> two_direct(g, a, 3, {.threads = 2});
  EXPECT_EQ((applied(two, r) - applied(two_direct, r)).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((applied(fd, r) - applied(fd_direct, r)).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((applied(fd_float, r) - applied(fd_float_direct, r)).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((applied(jacobi, r) - applied(jacobi_direct, r)).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((applied(none, r) - r).cwiseAbs().maxCoeff(), 0.0);
  // Jacobi is the inverse of A's diagonal.
  const Mat<double> dense = to_dense(a);
  EXPECT_LE((applied(jacobi, r) - r.cwiseQuotient(dense.diagonal())).norm(), 1e-12 * r.norm());
  // A float preconditioner is in float already.
  const NormalOperator<float> af(g, 2);
  const Preconditioner<float> fd32(
      g, af, {.kind = PreconditionerKind::kFourier, .fourier_in_float = true, .threads = 2});
  EXPECT_TRUE(fd32.fourier_in_float());
}

TEST(Preconditioner, EveryKindIsSymmetricPositiveDefinite) {
  const SystemGeometry g = test::small_geometry({"time_offsets.dt_s=[]"});
  const NormalOperator<double> a(g, 1);
  for (PreconditionerKind k : kPreconditionerKinds) {
    const Preconditioner<double> p(g, a, {.kind = k, .threads = 1});
    const Mat<double> m = to_dense(p);
    EXPECT_LE((m - m.transpose()).norm(), 1e-12 * m.norm()) << to_string(k);
    const Eigen::SelfAdjointEigenSolver<Mat<double>> eig(0.5 * (m + m.transpose()));
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0) << to_string(k);
  }
}

}  // namespace
}  // namespace tomo
