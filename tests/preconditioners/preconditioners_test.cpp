// Preconditioners: symmetric positive definite (dot-product test and dense eigenvalues), the
// Jacobi diagonal equal to A's, and the Fourier preconditioner close to A^-1 where A is
// nearly a convolution.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"
#include "preconditioners/identity.hpp"
#include "preconditioners/jacobi.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

template <class T>
class PreconditionerTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
TYPED_TEST_SUITE(PreconditionerTest, Scalars);

template <class M>
void expect_spd(const M& m, double tol) {
  const Mat<double> dense = to_dense(m).template cast<double>();
  EXPECT_LE((dense - dense.transpose()).norm(), tol * dense.norm());
  const Eigen::SelfAdjointEigenSolver<Mat<double>> eig(0.5 * (dense + dense.transpose()));
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
}

TYPED_TEST(PreconditionerTest, AllAreSymmetricPositiveDefinite) {
  using T = TypeParam;
  for (const auto& overrides : {std::vector<std::string>{},
                                std::vector<std::string>{"reconstruction.oversampling=2"},
                                test::kConeCoordinates}) {
    const SystemGeometry g = test::small_geometry(overrides);
    const NormalOperator<T> a(g, 2);
    const IdentityPreconditioner<T> id(a.rows());
    const JacobiPreconditioner<T> jac(g, a);
    const FourierPreconditioner<T> fd(g, {.threads = 2});
    EXPECT_LE(test::dot_test_mismatch(jac), test::dot_tolerance<T>());
    EXPECT_LE(test::dot_test_mismatch(fd), test::dot_tolerance<T>());
    const double tol = sizeof(T) == 8 ? 1e-12 : 1e-5;
    expect_spd(id, tol);
    expect_spd(jac, tol);
    expect_spd(fd, tol);
  }
}

TEST(Jacobi, ProbedDiagonalEqualsTheDenseDiagonal) {
  for (const auto& overrides : {std::vector<std::string>{},
                                std::vector<std::string>{"reconstruction.oversampling=2"},
                                std::vector<std::string>{"reconstruction.oversampling=3"},
                                test::kConeCoordinates}) {
    const SystemGeometry g = test::small_geometry(overrides);
    const NormalOperator<double> a(g, 2);
    const Vec<double> dense_diag = to_dense(a).diagonal();
    const Vec<double> probed = probe_diagonal(g, a);
    EXPECT_LE((probed - dense_diag).norm(), 1e-12 * dense_diag.norm());
  }
}

TEST(Fourier, FftSizesHaveSmallFactors) {
  EXPECT_EQ(fft_friendly_size(63), 64);
  EXPECT_EQ(fft_friendly_size(147), 150);
  EXPECT_EQ(fft_friendly_size(121), 126);
  EXPECT_EQ(fft_friendly_size(1), 2);
}

// On a single ground layer seen by one on-axis NGS over a periodic-like interior, A is
// close to a convolution: M^-1 A must be close to the identity on smooth vectors.
TEST(Fourier, InvertsANearConvolution) {
  const std::string yaml = R"(
telescope: {diameter_m: 16.0}
frame_rate_hz: 100
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers: [{altitude_m: 0, cn2_fraction: 1.0}]
wfs: [{subapertures: 16, x_arcsec: 0, y_arcsec: 0, valid_threshold: 0.01, noise: {sigma_rad: 1.0e-6}}]
)";
  const SystemGeometry g = parse_config(yaml);
  const NormalOperator<double> a(g, 1);
  const FourierPreconditioner<double> fd(g);
  const Grid& grid = g.grids[0];
  // A smooth bump well inside the grid, where the aperture covers everything.
  Vec<double> x = Vec<double>::Zero(a.cols());
  for (int j = 0; j < grid.ny; ++j)
    for (int i = 0; i < grid.nx; ++i) {
      const double r2 = std::pow(grid.x(i), 2) + std::pow(grid.y(j), 2);
      x[j * grid.nx + i] = std::exp(-r2 / 8.0);
    }
  Vec<double> ax(a.rows()), max(a.rows());
  a.apply(x, ax);
  fd.apply(ax, max);
  EXPECT_LT((max - x).norm(), 0.1 * x.norm());
}

}  // namespace
}  // namespace tomo
