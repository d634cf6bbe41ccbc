// The normal operator: symmetric positive definite on small cases (dense eigenvalues),
// consistent with its pieces, and independent of the thread count bit for bit.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

class NormalOperatorTest : public ::testing::TestWithParam<std::vector<std::string>> {};

TEST_P(NormalOperatorTest, IsSymmetricPositiveDefinite) {
  const SystemGeometry g = test::small_geometry(GetParam());
  const NormalOperator<double> a(g, 2);
  const Mat<double> dense = to_dense(a);
  EXPECT_LE((dense - dense.transpose()).norm(), 1e-13 * dense.norm());
  const Eigen::SelfAdjointEigenSolver<Mat<double>> eig(0.5 * (dense + dense.transpose()));
  const double lo = eig.eigenvalues().minCoeff(), hi = eig.eigenvalues().maxCoeff();
  EXPECT_GT(lo, 0.0);
  EXPECT_GT(lo, 1e-14 * hi) << "numerically singular: condition " << hi / lo;
}

TEST_P(NormalOperatorTest, EqualsModelPlusRegulariser) {
  const SystemGeometry g = test::small_geometry(GetParam());
  const NormalOperator<double> a(g, 2);
  const Vec<double> x = test::random_vector<double>(a.cols(), 3);
  Vec<double> ax(a.rows()), s(a.model().rows()), ws(s.size()), mt(a.cols()), lx(a.cols()),
      llx(a.cols());
  a.apply(x, ax);
  a.model().apply(x, s);
  for (int k = 0; k < g.n_offsets(); ++k)
    for (int w = 0; w < g.n_wfs(); ++w) {
      const Index off = k * g.n_slopes() + g.wfs_slope_offset(w);
      a.weights().weight(k * g.n_wfs() + w).apply(s.data() + off, ws.data() + off);
    }
  a.model().apply_adjoint(ws, mt);
  a.regulariser().apply(x, lx);
  a.regulariser().apply_adjoint(lx, llx);
  Vec<double> expect = mt + llx;
  for (int l = 0; l < g.n_layers(); ++l)
    expect.segment(g.layer_offset(l), g.grids()[l].size()) +=
        a.epsilon(l) * x.segment(g.layer_offset(l), g.grids()[l].size());
  EXPECT_LE((ax - expect).norm(), 1e-12 * expect.norm());
  // The right-hand side is the weighted adjoint of the model.
  Vec<double> b(a.cols());
  a.rhs(s, b);
  a.model().apply_adjoint(ws, mt);
  EXPECT_LE((b - mt).norm(), 1e-12 * mt.norm());
}

TEST_P(NormalOperatorTest, ThreadCountDoesNotChangeTheResult) {
  const SystemGeometry g = test::small_geometry(GetParam());
  const NormalOperator<float> a1(g, 1), a2(g, 2);
  const Vec<float> x = test::random_vector<float>(a1.cols(), 9);
  Vec<float> y1(a1.rows()), y2(a2.rows());
  a1.apply(x, y1);
  a2.apply(x, y2);
  EXPECT_EQ((y1 - y2).cwiseAbs().maxCoeff(), 0.0f);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, NormalOperatorTest,
    ::testing::Values(std::vector<std::string>{}, std::vector<std::string>{"time_offsets.dt_s=[]"},
                      std::vector<std::string>{"reconstruction.oversampling=2"}));

}  // namespace
}  // namespace tomo
