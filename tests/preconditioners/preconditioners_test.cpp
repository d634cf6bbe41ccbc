// Preconditioners: symmetric positive definite (dot-product test and dense eigenvalues), the
// Jacobi diagonal equal to A's, the Fourier preconditioner close to A^-1 where A is nearly a
// convolution, and its pruned transforms equal to full 2-D FFTs of the zero-padded arrays.
#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <sys/stat.h>

#include "core/adaptive_split.hpp"
#include "fft/padded_fft.hpp"
#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "operators/ray_trace.hpp"
#include "preconditioners/fourier.hpp"
#include "preconditioners/half.hpp"
#include "preconditioners/identity.hpp"
#include "preconditioners/jacobi.hpp"
#include "preconditioners/two_level.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"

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
  for (const auto& overrides :
       {std::vector<std::string>{}, std::vector<std::string>{"reconstruction.oversampling=2"},
        test::kConeCoordinates}) {
    const SystemGeometry g = test::small_geometry(overrides);
    const NormalOperator<T> a(g, 2);
    const IdentityPreconditioner<T> id(a.rows());
    const JacobiPreconditioner<T> jac(g, a);
    const FourierPreconditioner<T> fd(g, {.threads = 2});
    const TwoLevelPreconditioner<T> two(g, a, 3, {.threads = 2});
    EXPECT_LE(test::dot_test_mismatch(jac), test::dot_tolerance<T>());
    EXPECT_LE(test::dot_test_mismatch(fd), test::dot_tolerance<T>());
    EXPECT_LE(test::dot_test_mismatch(two), test::dot_tolerance<T>());
    const double tol = sizeof(T) == 8 ? 1e-12 : 1e-5;
    expect_spd(id, tol);
    expect_spd(jac, tol);
    expect_spd(fd, tol);
    expect_spd(two, tol);
  }
}

// The two-level preconditioner against its definition evaluated densely: F^-1 (the FD
// preconditioner, applied to every unit vector) plus Z E^-1 Z^T, with the hat functions written
// here from their formula, E = Z^T A Z from the dense A in double and a dense Cholesky solve;
// one spacing on every layer, and one per layer.
TYPED_TEST(PreconditionerTest, TwoLevelIsFdPlusTheDenseGalerkinCoarseCorrection) {
  using T = TypeParam;
  for (const auto& overrides : {std::vector<std::string>{}, test::kConeCoordinates}) {
    const SystemGeometry g = test::small_geometry(overrides);
    const NormalOperator<T> a(g, 2);
    const Mat<double> ad = to_dense(NormalOperator<double>(g, 1));
    const FourierPreconditioner<T> fd(g, {.threads = 2});
    std::vector<std::vector<int>> cases = {{2}, {3}, {5}};
    std::vector<int> mixed;  // 2, 3, 5, 2, ... over the layers
    for (int l = 0; l < g.n_layers(); ++l) mixed.push_back(std::vector<int>{2, 3, 5}[l % 3]);
    ASSERT_GE(g.n_layers(), 2);
    cases.push_back(mixed);
    for (const std::vector<int>& spacings : cases) {
      const bool per_layer = spacings.size() > 1;
      const TwoLevelPreconditioner<T> two(g, a, spacings[0], {.threads = 2},
                                          per_layer ? spacings : std::vector<int>{});
      const std::string label = "spacings " + ::testing::PrintToString(spacings);
      // Z: one column per coarse node (layer by layer, row by row).
      std::vector<Vec<double>> hats;
      for (int l = 0; l < g.n_layers(); ++l) {
        const int s = spacings[per_layer ? std::size_t(l) : 0];
        ASSERT_EQ(two.spacing(l), s) << label;
        const Grid& grid = g.grids()[l];
        const int cnx = (grid.nx - 2) / s + 2, cny = (grid.ny - 2) / s + 2;
        for (int cj = 0; cj < cny; ++cj)
          for (int ci = 0; ci < cnx; ++ci) {
            Vec<double> z = Vec<double>::Zero(a.cols());
            for (int j = 0; j < grid.ny; ++j)
              for (int i = 0; i < grid.nx; ++i) {
                const double w = std::max(0.0, 1.0 - std::abs(i - ci * s) / double(s)) *
                                 std::max(0.0, 1.0 - std::abs(j - cj * s) / double(s));
                z[g.layer_offset(l) + Index(j) * grid.nx + i] = w;
              }
            hats.push_back(z);
          }
      }
      Mat<double> z(a.cols(), Index(hats.size()));
      for (std::size_t c = 0; c < hats.size(); ++c) z.col(Index(c)) = hats[c];
      ASSERT_EQ(z.cols(), two.coarse_size()) << label;
      const Mat<double> e = z.transpose() * ad * z;
      const Mat<double> expected =
          to_dense(fd).template cast<double>() + z * e.llt().solve(z.transpose());
      const Mat<double> got = to_dense(two).template cast<double>();
      // E's condition number (about 1e6 here) sets the double tolerance.
      const double tol = sizeof(T) == 8 ? 1e-8 : 1e-5;
      EXPECT_LE((got - expected).norm(), tol * expected.norm()) << label;
    }
  }
}

// E formed by probing groups of coarse nodes is the one formed a column at a time, bit for
// bit (so is the preconditioner), with fewer applications of A than coarse nodes and no value
// outside the bounds (no fall-back to columns): on the small geometry, at oversampling 2 (with
// an amplitude map too: its gradient has its own code), in cone coordinates, and on a larger
// telescope with more subapertures, with one spacing and one per layer.
TYPED_TEST(PreconditionerTest, TwoLevelProbedCoarseOperatorIsTheColumnByColumnOne) {
  using T = TypeParam;
  const std::vector<std::vector<std::string>> geometries = {
      {},
      {"reconstruction.oversampling=2"},
      {"reconstruction.oversampling=2", test::amplitude_override("wfs.0.pupil_amplitude", 4, 2)},
      test::kConeCoordinates,
      {"telescope.diameter_m=16", "wfs_defaults.subapertures=16"}};
  for (std::size_t k = 0; k < geometries.size(); ++k) {
    const SystemGeometry g = test::small_geometry(geometries[k]);
    const NormalOperator<T> a(g, 2);
    std::vector<int> mixed;
    for (int l = 0; l < g.n_layers(); ++l) mixed.push_back(std::vector<int>{2, 4}[l % 2]);
    for (const auto& [spacing, per_layer] :
         {std::pair{2, std::vector<int>{}}, {3, std::vector<int>{}}, {4, mixed}}) {
      const std::string label = "geometry " + std::to_string(k) + ", spacing " +
                                std::to_string(spacing) + ::testing::PrintToString(per_layer);
      const TwoLevelPreconditioner<T> probed(g, a, spacing, {.threads = 2}, per_layer);
      const TwoLevelPreconditioner<T> columns(g, a, spacing, {.threads = 2}, per_layer,
                                              CoarseForming::by_columns);
      EXPECT_TRUE(probed.coarse_probed()) << label;
      EXPECT_FALSE(columns.coarse_probed()) << label;
      EXPECT_EQ(columns.probe_applications(), columns.coarse_size()) << label;
      EXPECT_LT(probed.probe_applications(), probed.coarse_size()) << label;
      EXPECT_EQ(probed.coarse_nonzeros(), columns.coarse_nonzeros()) << label;
      EXPECT_EQ(probed.factor_nonzeros(), columns.factor_nonzeros()) << label;
      const Vec<T> r = Vec<T>::Random(a.rows());
      Vec<T> z1(a.rows()), z2(a.rows());
      probed.apply(r, z1);
      columns.apply(r, z2);
      EXPECT_EQ(z1, z2) << label;
    }
  }
}

TYPED_TEST(PreconditionerTest, TwoLevelIsBitIdenticalAcrossThreadCounts) {
  using T = TypeParam;
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const NormalOperator<T> a(g, 2);
  const Vec<T> r = test::random_vector<T>(a.cols(), 5);
  Vec<T> z1(a.cols()), z3(a.cols());
  TwoLevelPreconditioner<T>(g, a, 2, {.threads = 1}).apply(r, z1);
  TwoLevelPreconditioner<T>(g, a, 2, {.threads = 3}).apply(r, z3);
  EXPECT_EQ((z1 - z3).cwiseAbs().maxCoeff(), T(0));
}

// The FD block solves' split over the threads follows their measured speeds; whatever the
// shares, the apply's bits are those of an even split and of one thread.
TYPED_TEST(PreconditionerTest, FourierIsBitIdenticalWhateverTheBlockSplit) {
  using T = TypeParam;
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const Vec<T> r = test::random_vector<T>(g.n_unknowns(), 6);
  Vec<T> one(r.size()), z(r.size());
  FourierPreconditioner<T>(g, {.threads = 1}).apply(r, one);
  FourierPreconditioner<T> fd(g, {.threads = 2});
  for (const std::vector<double>& shares :
       {std::vector<double>{0.5, 0.5}, {0.9, 0.1}, {0.1, 0.9}, {0.3, 0.7}}) {
    ASSERT_TRUE(fd.set_block_shares(shares));
    EXPECT_NEAR(fd.block_shares()[0], shares[0] / (shares[0] + shares[1]), 1e-15);
    fd.apply(r, z);
    EXPECT_EQ((z - one).cwiseAbs().maxCoeff(), T(0)) << shares[0];
  }
  EXPECT_FALSE(fd.set_block_shares({1.0}));
  EXPECT_FALSE(fd.set_block_shares({1.0, 0.0}));
  EXPECT_FALSE(fd.set_block_shares({1.0, std::nan("")}));
}

TEST(AdaptiveSplit, CoversTheItemsAndMovesTowardTheFasterThread) {
  AdaptiveSplit split(2);
  const Index n = 1000;
  EXPECT_EQ(split.begin(0, n), 0);
  EXPECT_EQ(split.begin(1, n), 500);
  EXPECT_EQ(split.begin(2, n), n);
  // Thread 1 took twice as long for as many items: its share falls toward 1/3, a quarter of
  // the way per update, and the split stays contiguous and whole.
  split.record(0, 1.0);
  split.record(1, 2.0);
  split.update(n);
  EXPECT_NEAR(split.shares()[0], 0.75 * 0.5 + 0.25 * (2.0 / 3.0), 1e-12);
  EXPECT_NEAR(split.shares()[0] + split.shares()[1], 1.0, 1e-12);
  for (int k = 0; k < 100; ++k) {
    // Thread 1 is half as fast per item.
    const double c0 = double(split.begin(1, n)), c1 = double(n - split.begin(1, n));
    split.record(0, c0);
    split.record(1, 2.0 * c1);
    split.update(n);
  }
  EXPECT_NEAR(split.shares()[0], 2.0 / 3.0, 1e-3);
  EXPECT_EQ(split.begin(2, n), n);
  // A thread far slower is bounded to a quarter of an even share; a missing time teaches
  // nothing.
  for (int k = 0; k < 100; ++k) {
    split.record(0, 1e-6);
    split.record(1, 1.0);
    split.update(n);
  }
  EXPECT_GT(split.shares()[1], 0.11);  // 0.121: 0.125 renormalised with the other's
  EXPECT_LT(split.shares()[1], 0.13);
  const std::vector<double> before = split.shares();
  split.record(0, 0.0);
  split.record(1, 1.0);
  split.update(n);
  EXPECT_EQ(split.shares(), before);
}

TEST(TwoLevel, RefusesACoarseSpacingOutOfRange) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 1);
  for (int s : {-1, 0, 1, kMaxCoarseSpacing + 1}) {
    try {
      TwoLevelPreconditioner<double> two(g, a, s);
      ADD_FAILURE() << "spacing " << s << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("coarse_spacing: got " + std::to_string(s)),
                std::string::npos)
          << e.what();
    }
  }
}

TEST(TwoLevel, RefusesLayerSpacingsOfTheWrongCountOrOutOfRange) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 1);
  const int n = g.n_layers();
  auto refused = [&](const std::vector<int>& spacings, const std::string& expected) {
    try {
      TwoLevelPreconditioner<double> two(g, a, 4, {}, spacings);
      ADD_FAILURE() << ::testing::PrintToString(spacings) << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  refused(std::vector<int>(std::size_t(n + 1), 3),
          "coarse_layer_spacings: got " + std::to_string(n + 1) + " values, expected " +
              std::to_string(n) + " (one per layer)");
  refused({3}, "coarse_layer_spacings: got 1 values");
  std::vector<int> bad(std::size_t(n), 3);
  bad.back() = 1;
  refused(bad, "coarse_layer_spacings[" + std::to_string(n - 1) + "]: got 1, expected 2 to");
}

// A sparse SPD matrix with the structure of a coarse operator: a 2-D grid whose nodes couple
// with their neighbours within `radius`, plus a few long-range couplings, diagonally dominant.
Eigen::SparseMatrix<double> grid_spd(int n_side, int radius, unsigned seed) {
  const int n = n_side * n_side;
  std::vector<Eigen::Triplet<double>> t;
  std::uint32_t state = seed;
  auto uniform = [&] {
    state = state * 1664525u + 1013904223u;
    return double(state) / 4294967296.0;
  };
  std::vector<double> row_sum(std::size_t(n), 0.0);
  auto couple = [&](int a, int b, double v) {
    t.emplace_back(a, b, v);
    t.emplace_back(b, a, v);
    row_sum[std::size_t(a)] += std::abs(v);
    row_sum[std::size_t(b)] += std::abs(v);
  };
  for (int j = 0; j < n_side; ++j)
    for (int i = 0; i < n_side; ++i)
      for (int dj = 0; dj <= radius; ++dj)
        for (int di = -radius; di <= radius; ++di) {
          if ((dj == 0 && di <= 0) || i + di < 0 || i + di >= n_side || j + dj >= n_side) continue;
          couple(j * n_side + i, (j + dj) * n_side + i + di, uniform() - 0.5);
        }
  for (int k = 0; k < n / 10; ++k) {
    const int a = int(uniform() * n), b = int(uniform() * n);
    if (a != b) couple(a, b, 0.3 * (uniform() - 0.5));
  }
  for (int i = 0; i < n; ++i) t.emplace_back(i, i, row_sum[std::size_t(i)] + 0.01 + uniform());
  Eigen::SparseMatrix<double> e(n, n);
  e.setFromTriplets(t.begin(), t.end());
  return e;
}

// The supernodal factor applies (L L^T)^-1 of Eigen's sparse Cholesky factor: in double to
// rounding, in float within the matrix's condition number times float's rounding, and with
// runs of columns that do form blocks (so that the blocked loops are what is tested).
TEST(TwoLevel, SupernodalFactorSolvesWithTheSparseCholeskyFactor) {
  for (const auto& [side, radius] : {std::pair{12, 1}, std::pair{20, 2}, std::pair{9, 4}}) {
    const Eigen::SparseMatrix<double> e = grid_spd(side, radius, 7u + unsigned(side));
    const Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> llt(e);
    ASSERT_EQ(llt.info(), Eigen::Success);
    const Eigen::SparseMatrix<double>& l = llt.matrixL().nestedExpression();
    const SupernodalFactor<double> fd(l);
    const SupernodalFactor<float> ff(l);
    // Every supernode of 64 values or more large (its diagonal block inverted, on 2 threads).
    const SupernodalFactor<double> pd(l, 2, 64);
    const SupernodalFactor<float> pf(l, 2, 64), pf1(l, 1, 64);
    // The small supernodes split into two groups of subtrees, on two threads.
    const SupernodalFactor<float> ff2(l, 2);
    const std::string label =
        std::to_string(side) + " x " + std::to_string(side) + ", radius " + std::to_string(radius);
    EXPECT_EQ(fd.size(), e.rows()) << label;
    EXPECT_EQ(fd.nonzeros(), l.nonZeros()) << label;
    EXPECT_LT(fd.supernodes(), fd.size() * 3 / 4) << label;
    EXPECT_GT(fd.max_width(), 8) << label;
    EXPECT_GE(fd.stored_values(), fd.nonzeros()) << label;
    EXPECT_GT(ff2.group_values(0), 0) << label;
    EXPECT_GT(ff2.group_values(1), 0) << label;
    EXPECT_EQ(fd.parallel_values(), 0) << label;
    EXPECT_GT(pd.parallel_values(), pd.stored_values() / 2) << label;
    // Against the dense solve of P^T L L^T P in the factor's own ordering.
    const Mat<double> ld = Mat<double>(l);
    const Mat<double> ll = ld * ld.transpose();
    const double cond = [&] {
      const Eigen::SelfAdjointEigenSolver<Mat<double>> eig(ll);
      return eig.eigenvalues().maxCoeff() / eig.eigenvalues().minCoeff();
    }();
    Vec<double> work(std::max({fd.work_size(), ff.work_size(), pd.work_size(), pf.work_size(),
                               pf1.work_size(), ff2.work_size()}));
    for (int k = 0; k < 3; ++k) {
      const Vec<double> b = test::random_vector<double>(e.rows(), 40 + k);
      const Vec<double> expected = ll.llt().solve(b);
      Vec<double> xd = b, xf = b, yd = b, yf = b, yf1 = b;
      fd.solve_in_place(xd.data(), work.data());
      ff.solve_in_place(xf.data(), work.data());
      pd.solve_in_place(yd.data(), work.data());
      pf.solve_in_place(yf.data(), work.data());
      pf1.solve_in_place(yf1.data(), work.data());
      EXPECT_LE((xd - expected).norm(), 1e-12 * cond * expected.norm()) << label;
      EXPECT_LE((xf - expected).norm(), 1e-6 * cond * expected.norm()) << label;
      EXPECT_GT((xf - expected).norm(), 0.0) << label;  // float storage is in use
      EXPECT_LE((yd - expected).norm(), 1e-12 * cond * expected.norm()) << label;
      EXPECT_LE((yf - expected).norm(), 1e-6 * cond * expected.norm()) << label;
      EXPECT_EQ((yf - yf1).cwiseAbs().maxCoeff(), 0.0) << label;  // 2 threads as 1
      Vec<double> xf2 = b;
      ff2.solve_in_place(xf2.data(), work.data());
      EXPECT_EQ((xf2 - xf).cwiseAbs().maxCoeff(), 0.0) << label;
      const std::size_t before = allocation_count();  // the threads were started above
      pf.solve_in_place(yf.data(), work.data());
      ff.solve_in_place(xf.data(), work.data());
      EXPECT_EQ(allocation_count() - before, 0u) << label;
    }
    // The float factors' operators are symmetric positive definite: dense evaluations.
    for (const SupernodalFactor<float>* f : {&ff, &pf}) {
      Mat<double> inv(e.rows(), e.cols());
      for (Index j = 0; j < e.cols(); ++j) {
        Vec<double> x = Vec<double>::Unit(e.rows(), j);
        f->solve_in_place(x.data(), work.data());
        inv.col(j) = x;
      }
      EXPECT_LE((inv - inv.transpose()).norm(), 1e-12 * inv.norm()) << label;
      const Eigen::SelfAdjointEigenSolver<Mat<double>> eig(0.5 * (inv + inv.transpose()));
      EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0) << label;
    }
  }
}

TEST(TwoLevel, SupernodalFactorRefusesAnotherLayout) {
  // An upper triangle, and a column without its diagonal.
  const Eigen::SparseMatrix<double> e = grid_spd(6, 1, 3u);
  const Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> llt(e);
  const Eigen::SparseMatrix<double> upper = llt.matrixL().nestedExpression().transpose();
  EXPECT_THROW(SupernodalFactor<double>{upper}, std::logic_error);
  Eigen::SparseMatrix<double> no_diagonal(3, 3);
  no_diagonal.insert(1, 0) = 1.0;
  no_diagonal.insert(1, 1) = 1.0;
  no_diagonal.insert(2, 2) = 1.0;
  EXPECT_THROW(SupernodalFactor<double>{no_diagonal}, std::logic_error);
}

TEST(Jacobi, ProbedDiagonalEqualsTheDenseDiagonal) {
  for (const auto& overrides :
       {std::vector<std::string>{}, std::vector<std::string>{"reconstruction.oversampling=2"},
        std::vector<std::string>{"reconstruction.oversampling=3"}, test::kConeCoordinates}) {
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
  // The preconditioner's grid: the fast estimated sizes where they are within 1.2x.
  EXPECT_EQ(fft_fast_size(178), 192);  // elt_8lgs_wide (180 friendly)
  EXPECT_EQ(fft_fast_size(351), 400);  // elt_8lgs_ring300 (360)
  EXPECT_EQ(fft_fast_size(150), 160);
  EXPECT_EQ(fft_fast_size(127), 128);
  EXPECT_EQ(fft_fast_size(24), 24);    // small grids: the friendly size
  EXPECT_EQ(fft_fast_size(401), 420);  // 800 is more than 1.2 x 420
  EXPECT_EQ(fft_fast_size(700), 800);
  EXPECT_EQ(fft_fast_size(801), 810);
}

// The pruned, chunked transforms against FFTW's own 2-D transforms of the zero-padded arrays,
// with the spectra stored by rows and by columns:
// the grid's half-spectrum width (16) and the arrays' row counts are not multiples of the
// chunks, one array fills the grid, one is a single row. The second set of arrays splits
// evenly over 2 threads, which then run both passes of their own arrays (split_by_arrays);
// the first does not, and on 3 threads neither does: their passes are split over all tasks.
TYPED_TEST(PreconditionerTest, PaddedFftEqualsTheFullTransforms) {
  using T = TypeParam;
  using C = std::complex<T>;
  using Sizes = std::vector<typename PaddedFft<T>::Size>;
  const int nx = 30, ny = 22, nxc = nx / 2 + 1;
  for (const bool even : {false, true}) {
    SCOPED_TRACE(even ? "arrays split evenly over 2 threads" : "arrays split unevenly");
    const Sizes sizes = even ? Sizes{{30, 22}, {21, 17}, {13, 9}, {30, 22}}
                             : Sizes{{30, 22}, {13, 9}, {21, 17}, {5, 1}};
    const int L = int(sizes.size());
    Index n = 0;
    for (const auto& s : sizes) n += Index(s.nx) * s.ny;
    const Vec<T> in = Vec<T>::Random(n);

    FftwBuffer<T> real(std::size_t(L) * nx * ny);
    FftwBuffer<C> full(std::size_t(L) * nxc * ny);
    const FftwPlan2d<T> plan(nx, ny, L, real.data(), full.data(), 1);
    Index offset = 0;
    for (int a = 0; a < L; ++a) {
      for (int j = 0; j < sizes[a].ny; ++j)
        for (int i = 0; i < sizes[a].nx; ++i)
          real.data()[Index(a) * nx * ny + j * nx + i] = in[offset + j * sizes[a].nx + i];
      offset += Index(sizes[a].nx) * sizes[a].ny;
    }
    plan.forward();

    const double tol = sizeof(T) == 8 ? 1e-12 : 1e-5;
    for (const SpectrumLayout layout : {SpectrumLayout::rows, SpectrumLayout::columns}) {
      SCOPED_TRACE(layout == SpectrumLayout::rows ? "by rows" : "by columns");
      std::vector<Vec<T>> outs;
      for (const auto& [threads, measure] :
           {std::pair{1, false}, {2, false}, {2, true}, {3, false}}) {
        const PaddedFft<T> fft(nx, ny, sizes, threads, {.measure = measure}, layout);
        ASSERT_EQ(fft.layout(), layout);
        EXPECT_EQ(fft.split_by_arrays(), even && threads == 2) << threads << " threads";
        for (int repeat = 0; repeat < 2; ++repeat) {  // the padding must stay zero
          fft.forward(in.data());
          double err = 0, ref = 0;
          for (int a = 0; a < L; ++a)
            for (int q = 0; q < ny; ++q)
              for (int p = 0; p < nxc; ++p) {
                const C want = full.data()[a * ny * nxc + q * nxc + p];  // FFTW's: row by row
                const C got = fft.spectrum()[a * fft.plane() + fft.at(p, q)];
                err = std::max(err, double(std::abs(got - want)));
                ref = std::max(ref, double(std::abs(want)));
              }
          EXPECT_LE(err, tol * ref) << threads << " threads, call " << repeat;
          Vec<T> out(n);
          fft.inverse(out.data(), T(1) / T(nx * ny));
          EXPECT_LE((out - in).norm(), tol * in.norm()) << threads << " threads, call " << repeat;
          outs.push_back(out);
        }
      }
      // Bit-identical whatever the thread count and the split (FFTW_ESTIMATE plans).
      for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(outs[k], outs[0]) << k;
      for (std::size_t k = 6; k < 8; ++k) EXPECT_EQ(outs[k], outs[0]) << k;
      {
        // Called inside another parallel region with nested regions off, a 2-thread
        // transform gets a team of one: every array is still transformed.
        const PaddedFft<T> fft(nx, ny, sizes, 2, {}, layout);
        const int levels = omp_get_max_active_levels();
        omp_set_max_active_levels(1);
        Vec<T> out = Vec<T>::Zero(n);
#pragma omp parallel num_threads(2)
        {
#pragma omp single
          {
            fft.forward(in.data());
            fft.inverse(out.data(), T(1) / T(nx * ny));
          }
        }
        omp_set_max_active_levels(levels);
        EXPECT_EQ(out, outs[0]);
      }
      // The layout and the index agree.
      const PaddedFft<T> fft(nx, ny, sizes, 1, {}, layout);
      for (Index f = 0; f < Index(ny) * nxc; ++f) {
        const auto [p, q] = fft.frequency(f);
        ASSERT_TRUE(p >= 0 && p < nxc && q >= 0 && q < ny) << f;
        EXPECT_EQ(fft.at(p, q), f);
      }
    }
    // Automatic: rows on small grids, columns on large ones.
    EXPECT_EQ(PaddedFft<T>(nx, ny, sizes, 1).layout(), SpectrumLayout::rows);
  }
  EXPECT_EQ(PaddedFft<T>(512, 160, {{300, 100}}, 1).layout(), SpectrumLayout::columns);
}

// FFTW_MEASURE plans are timed, but FFTW keeps the plans it measured: two preconditioners
// of one process give the same bits.
TEST(Fourier, MeasuredPlansAreReproducibleWithinAProcess) {
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const FourierPreconditioner<double> a(g, {.threads = 2, .planning = {.measure = true}});
  const FourierPreconditioner<double> b(g, {.threads = 2, .planning = {.measure = true}});
  const Vec<double> r = Vec<double>::Random(a.rows());
  Vec<double> za(a.rows()), zb(a.rows());
  a.apply(r, za);
  b.apply(r, zb);
  EXPECT_EQ(za, zb);
}

// What FFTW's planner remembers (its wisdom), as text.
template <class T>
std::string process_wisdom() {
  const auto lock = lock_fftw_planner();
  char* w = FftwTraits<T>::export_wisdom();
  std::string text = w != nullptr ? w : "";
  std::free(w);
  return canonical_wisdom(text);
}

template <class T>
Vec<T> fd_apply(const SystemGeometry& g, const FftPlanning& planning) {
  const FourierPreconditioner<T> fd(g, {.threads = 2, .planning = planning});
  Vec<T> r(fd.rows());
  for (Index i = 0; i < r.size(); ++i) r[i] = T(std::sin(0.37 * double(i)));
  Vec<T> z(fd.rows());
  fd.apply(r, z);
  return z;
}

// Plans a 1-D transform of n points (FFTW_MEASURE, or only from wisdom), under the planner
// lock unless the caller holds it; true if FFTW made a plan.
template <class T>
bool plan_1d(int n, unsigned flags, bool lock = true) {
  using Traits = FftwTraits<T>;
  FftwBuffer<std::complex<T>> buf{std::size_t(n)};
  auto* data = reinterpret_cast<typename Traits::Complex*>(buf.data());
  std::unique_lock<std::mutex> guard;
  if (lock) guard = lock_fftw_planner();
  const int dims[1] = {n};
  auto plan =
      Traits::many_dft(1, dims, 1, data, nullptr, 1, n, data, nullptr, 1, n, FFTW_FORWARD, flags);
  if (plan == nullptr) return false;
  Traits::destroy(plan);
  return true;
}

// The inode of a file: a rewrite goes through a rename, so it changes the inode.
ino_t inode(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 ? st.st_ino : 0;
}

std::string temp_path(const std::string& name) {
  const std::string path = ::testing::TempDir() + "tomo_" + name;
  std::filesystem::remove(path);
  return path;
}

// Planning sets FFTW's wisdom aside: the wisdom of the program that embeds the engine
// (here, a measured plan of the test's own) is neither used nor changed by any planning mode,
// and plans measured by one instance do not reach a later estimated one.
TYPED_TEST(PreconditionerTest, PlanningLeavesTheProcessWisdomAsItFoundIt) {
  using T = TypeParam;
  using Traits = FftwTraits<T>;
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const Vec<T> estimated = fd_apply<T>(g, {});
  ASSERT_TRUE(plan_1d<T>(64, FFTW_MEASURE));
  ASSERT_TRUE(plan_1d<T>(64, FFTW_ESTIMATE | FFTW_WISDOM_ONLY));  // the wisdom is there
  {
    // Inside an estimate session no wisdom is: FFTW would plan only from wisdom, and can't.
    const FftwPlanningSession<T> session({});
    EXPECT_FALSE(plan_1d<T>(64, FFTW_ESTIMATE | FFTW_WISDOM_ONLY, false));
  }
  ASSERT_TRUE(plan_1d<T>(64, FFTW_ESTIMATE | FFTW_WISDOM_ONLY));  // and back after it
  {
    const auto lock = lock_fftw_planner();
    Traits::threads(3);
  }
  const std::string host = process_wisdom<T>();
  const std::string file = temp_path(std::string("isolation_") + Traits::kName);
  fd_apply<T>(g, {.measure = true});
  EXPECT_EQ(process_wisdom<T>(), host);
  fd_apply<T>(g, {.wisdom_file = file});
  EXPECT_EQ(process_wisdom<T>(), host);
  // The file's measured plans loaded into the process: estimated instances still ignore them.
  {
    const auto lock = lock_fftw_planner();
    std::ifstream in(file);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    ASSERT_TRUE(Traits::import_wisdom(text.c_str()));
  }
  EXPECT_EQ(fd_apply<T>(g, {}), estimated);
  {
    const auto lock = lock_fftw_planner();
    EXPECT_EQ(Traits::planner_threads(), 3);  // FFTW's thread count restored too
    Traits::threads(1);
    Traits::forget_wisdom();
  }
  std::filesystem::remove(file);
}

// A wisdom file gives every instance the plans measured when the file was made: the same
// bits each time (in another process too: nothing else reaches the planner). A geometry whose
// plans the file lacks adds them; the file is not rewritten otherwise.
TYPED_TEST(PreconditionerTest, AWisdomFileGivesTheSamePlansEveryTime) {
  using T = TypeParam;
  const std::string file = temp_path(std::string("wisdom_") + FftwTraits<T>::kName);
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const Vec<T> first = fd_apply<T>(g, {.wisdom_file = file});
  ASSERT_TRUE(std::filesystem::exists(file));
  const auto read = [&] {
    std::ifstream in(file);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const std::string made = read();
  EXPECT_EQ(made.rfind("(fftw-3", 0), 0u) << made.substr(0, 40);
  const ino_t written = inode(file);
  EXPECT_EQ(fd_apply<T>(g, {.wisdom_file = file}), first);
  EXPECT_EQ(read(), made);
  EXPECT_EQ(inode(file), written);  // not rewritten

  const SystemGeometry other = test::small_geometry({"reconstruction.oversampling=2"});
  fd_apply<T>(other, {.wisdom_file = file});
  EXPECT_GT(read().size(), made.size());
  EXPECT_EQ(fd_apply<T>(g, {.wisdom_file = file}), first);
  std::filesystem::remove(file);
}

TEST(Fourier, AFileThatIsNotWisdomOfItsPrecisionIsAnError) {
  const SystemGeometry g = test::small_geometry(test::kConeCoordinates);
  const std::string junk = temp_path("junk_wisdom");
  std::ofstream(junk) << "not wisdom\n";
  const std::string doubles = temp_path("double_wisdom");
  fd_apply<double>(g, {.wisdom_file = doubles});
  ASSERT_TRUE(plan_1d<double>(48, FFTW_MEASURE));  // the process's own wisdom
  const std::string before = process_wisdom<double>();
  const auto message = [&](auto scalar, const std::string& file) {
    try {
      fd_apply<decltype(scalar)>(g, {.wisdom_file = file});
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(0.0, junk), "FFT wisdom file '" + junk +
                                    "': not FFTW wisdom for double precision from this FFTW (" +
                                    fftw_version +
                                    "; float and double need a file each): it begins 'not "
                                    "wisdom'");
  EXPECT_NE(message(0.0f, doubles).find("'" + doubles + "': not FFTW wisdom for float"),
            std::string::npos);
  EXPECT_NE(message(0.0f, doubles).find("it begins '(fftw-3"), std::string::npos);
  EXPECT_EQ(process_wisdom<double>(), before);  // restored after the failure too
  std::filesystem::remove(junk);
  std::filesystem::remove(doubles);
}

// The float preconditioner stores its unit factors in half precision (FactorStorage), the
// double one in float: the two applies must agree to the
// rounding of half precision, amplified by the blocks' conditioning, on every geometry (on
// elt_8lgs_ring300 they differ by 4e-4; here, with two layers, by 1e-7).
TEST(Fourier, FloatAndDoubleAgreeToTheirFactorsPrecision) {
  for (const auto& overrides :
       {std::vector<std::string>{}, std::vector<std::string>{"reconstruction.oversampling=2"},
        test::kConeCoordinates}) {
    const SystemGeometry g = test::small_geometry(overrides);
    const FourierPreconditioner<float> f(g, {.threads = 2});
    const FourierPreconditioner<double> d(g, {.threads = 2});
    const Vec<double> r = Vec<double>::Random(d.rows());
    Vec<double> zd(d.rows());
    Vec<float> zf(f.rows());
    d.apply(r, zd);
    f.apply(r.cast<float>(), zf);
    EXPECT_LE((zf.cast<double>() - zd).norm(), 2e-3 * zd.norm());
  }
}

// The preconditioner in float for a double solver is the float one on the input rounded to
// float, widened: bit for bit, with both layouts of the spectra.
TEST(Fourier, InFloatIsTheFloatApplyOnTheRoundedInput) {
  const SystemGeometry g = test::small_geometry({"reconstruction.oversampling=2"});
  for (const SpectrumLayout layout : {SpectrumLayout::rows, SpectrumLayout::columns}) {
    const FourierPreconditionerInFloat mixed(g, {.threads = 2, .layout = layout});
    const FourierPreconditioner<float> f(g, {.threads = 2, .layout = layout});
    ASSERT_EQ(mixed.rows(), f.rows());
    EXPECT_EQ(mixed.memory_bytes(), f.memory_bytes());
    const Vec<double> r = Vec<double>::Random(f.rows());
    Vec<double> z = Vec<double>::Constant(f.rows(), std::nan(""));
    Vec<float> zf(f.rows());
    mixed.apply(r, z);
    f.apply(r.cast<float>(), zf);
    const Vec<double> widened = zf.cast<double>();
    EXPECT_EQ(std::memcmp(z.data(), widened.data(), sizeof(double) * std::size_t(z.size())), 0);
    EXPECT_GT(z.norm(), 0.0);
  }
}

// A slope noise of 1e-25 rad puts the blocks near 1e50: their pivots 1/D^2 leave float's
// range, and update() must say so rather than store zeros.
TYPED_TEST(PreconditionerTest, FactorsOutOfTheirStorageRangeAreAnError) {
  using T = TypeParam;
  // Beyond the configuration's bounds (so built from an edited GeometryConfig): the C++ API
  // takes any value, and the preconditioner refuses what its storage cannot hold.
  GeometryConfig c = test::small_geometry().config();
  for (WfsConfig& w : c.wfs) w.noise.sigma_rad = 1.0e-25;
  const SystemGeometry g(c);
  try {
    const FourierPreconditioner<T> fd(g);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {  // the caller's values: a refusal, not a fault
    EXPECT_NE(std::string(e.what()).find("leave the range"), std::string::npos) << e.what();
  }
}

// The stored factors' half precision: every zero or normal value survives encode(widen(h));
// a value halfway between two neighbours rounds to the even one; below 2^-14 is zero; and the
// build's widening (F16C where it has it) gives the same floats as the portable one.
TEST(Half, EncodeAndWidenAgreeOnEveryZeroOrNormalValue) {
  std::uint16_t h[8];
  float wide[8], portable[8];
  for (std::uint32_t v = 0; v < 0x10000u; v += 8) {
    for (std::uint32_t w = 0; w < 8; ++w) {
      const std::uint32_t x = v + w, magnitude = x & 0x7fffu;
      const bool normal_or_zero = magnitude == 0 || (magnitude >= 0x0400u && magnitude < 0x7c00u);
      h[w] = std::uint16_t(normal_or_zero ? x : 0u);
    }
    half::widen8(h, wide);
    half::widen8_portable(h, portable);
    for (int w = 0; w < 8; ++w) {
      ASSERT_EQ(std::bit_cast<std::uint32_t>(wide[w]), std::bit_cast<std::uint32_t>(portable[w]))
          << std::hex << h[w];
      ASSERT_EQ(half::encode(wide[w]), h[w]) << std::hex << h[w];
    }
  }
  EXPECT_EQ(half::encode(1.0 + 0.5 * 0x1p-10), 0x3c00u);  // tie: down to the even 1.0
  EXPECT_EQ(half::encode(1.0 + 1.5 * 0x1p-10), 0x3c02u);  // tie: up to the even 1 + 2^-9
  EXPECT_EQ(half::encode(1.0 + 0.6 * 0x1p-10), 0x3c01u);
  EXPECT_EQ(half::encode(-2.0), 0xc000u);
  EXPECT_EQ(half::encode(0.9 * 0x1p-14), 0x0000u);  // a subnormal becomes zero
  EXPECT_EQ(half::encode(65504.0), 0x7bffu);        // the largest half
}

TEST(PaddedFft, RejectsArraysLargerThanTheGrid) {
  try {
    PaddedFft<double> fft(16, 16, {{8, 8}, {17, 4}}, 1);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("array 1 is 17 x 4"), std::string::npos) << e.what();
  }
}

// M^-1 = P^T F^-1 B(k)^-1 F P against a dense evaluation: the blocks B(k) of fourier.hpp's
// formula written out again here, naive DFTs of the zero-padded layers and a dense solve per
// frequency. Four layers, three LGS and one previous step with wind, oversampling 1 and 2:
// the layer coupling at L > 2, every beam's and time offset's shifts, the gradient and
// regulariser symbols, the factor storage and the pruned transforms. The half spectrum's
// columns kx = 0 and pi count once and the others twice, as a real inverse transform counts
// them; on those two columns the negative ky take the conjugate of the positive ky's block,
// B(-kx, ky) (fourier.hpp), which at kx = pi differs from B(pi, ky) when the shifts are not
// whole grid steps. With oversampling 1 the beams' terms do not vanish there.
TYPED_TEST(PreconditionerTest, FourierEqualsADenseEvaluationOfItsBlocks) {
  using T = TypeParam;
  using Cd = std::complex<double>;
  for (const auto& [os, layout] : {std::pair{1, SpectrumLayout::rows},
                                   {2, SpectrumLayout::rows},
                                   {1, SpectrumLayout::columns},
                                   {2, SpectrumLayout::columns}}) {
    SCOPED_TRACE("oversampling " + std::to_string(os) +
                 (layout == SpectrumLayout::rows ? ", spectra by rows" : ", spectra by columns"));
    // The small test case with four layers and three LGS at 20 km of different noise.
    const SystemGeometry g = test::small_geometry(
        {"atmosphere.layers=[{altitude_m: 0, cn2_fraction: 0.5, wind_speed_ms: 5.3, "
         "wind_direction_deg: 30}, {altitude_m: 2300, cn2_fraction: 0.2, wind_speed_ms: 9.1, "
         "wind_direction_deg: 110}, {altitude_m: 5100, cn2_fraction: 0.2, wind_speed_ms: 12.7, "
         "wind_direction_deg: 200}, {altitude_m: 9700, cn2_fraction: 0.1, wind_speed_ms: 21.4, "
         "wind_direction_deg: 290}]",
         "wfs_defaults.range_m=20000",
         "wfs=[{radius_arcsec: 21.3, angle_deg: 10, noise: {sigma_rad: 1.0e-7}}, "
         "{radius_arcsec: 17.9, angle_deg: 130, noise: {sigma_rad: 2.0e-7}}, "
         "{radius_arcsec: 19.1, angle_deg: 250, noise: {photons: 700, read_noise_e: 3, "
         "window_pixels: 8, elongation: {sodium_altitude_km: 20, sodium_half_width_km: 1, "
         "launch_x_m: 1.5}}}]",
         "reconstruction={cone_coordinates: true, oversampling: " + std::to_string(os) + "}"});
    const int L = g.n_layers();
    ASSERT_EQ(L, 4);
    ASSERT_TRUE(g.wfs()[2].elongated());
    const FourierPreconditioner<T> fd(g, {.threads = 2, .layout = layout});
    const int nx = fd.fft_nx(), ny = fd.fft_ny(), nxc = nx / 2 + 1;
    EXPECT_EQ(fourier_grid(g), (std::array<int, 2>{nx, ny}));
    std::vector<Index> first(std::size_t(L) + 1, 0);
    for (int l = 0; l < L; ++l) first[l + 1] = first[l] + g.grids()[l].size();
    ASSERT_EQ(first[L], fd.rows());

    Vec<double> r(fd.rows());
    for (Index i = 0; i < r.size(); ++i)
      r[i] = std::sin(1.7 * double(i)) + 0.3 * std::cos(0.11 * double(i));
    Vec<T> z(fd.rows());
    fd.apply(r.cast<T>(), z);

    // The beams: one per WFS and time offset, weight 1/(sigma os)^2 (elongated spots: the
    // subapertures' mean of the inverse covariance's diagonal, over os^2), a shift per layer. The
    // shifts are read off the ray tracing itself, not from fourier.hpp's formula: bilinear
    // interpolation is exact on a linear function, so tracing the ramps f(i, j) = i and
    // g(i, j) = j of a layer to the beam's first aperture node gives that node's position in
    // the layer's grid units. In cone coordinates every later node is a whole number of steps
    // further, so the beam is that shift; a shift common to all layers of a beam (here the
    // half pupil from the first node to the centre) cancels in conj(h_bm) h_bl.
    struct Beam {
      double weight, pitch;
      std::vector<double> sx, sy;
    };
    std::vector<Beam> beams;
    for (int k = 0; k < g.n_offsets(); ++k)
      for (const Wfs& w : g.wfs()) {
        double weight = 1.0 / std::pow(w.noise.sigma_rad, 2);
        if (w.elongated()) {
          weight = 0.0;
          for (int s = 0; s < w.n_valid(); ++s) {
            const SlopeCovariance c = w.covariance(s);
            weight += 0.5 * (c.xx + c.yy) / (c.xx * c.yy - c.xy * c.xy) / w.n_valid();
          }
        }
        Beam b{weight / (os * os), w.pitch_m, {}, {}};
        const RayTrace<double> ray(g, w.nodes(g.oversampling()), w.star, g.offset_s(k));
        for (int l = 0; l < L; ++l) {
          const Grid& grid = g.grids()[l];
          Vec<double> ramp_x(grid.size()), ramp_y(grid.size());
          for (int j = 0; j < grid.ny; ++j)
            for (int i = 0; i < grid.nx; ++i) {
              ramp_x[Index(j) * grid.nx + i] = i;
              ramp_y[Index(j) * grid.nx + i] = j;
            }
          Vec<double> at_x = Vec<double>::Zero(ray.rows()), at_y = Vec<double>::Zero(ray.rows());
          ray.add_layer(l, ramp_x.data(), at_x.data());
          ray.add_layer(l, ramp_y.data(), at_y.data());
          // Unit steps: node (1, 0) one grid step further along x, node (0, 1) along y.
          EXPECT_NEAR(at_x[1] - at_x[0], 1.0, 1e-9);
          EXPECT_NEAR(at_y[ray.nodes().nx] - at_y[0], 1.0, 1e-9);
          b.sx.push_back(at_x[0]);
          b.sy.push_back(at_y[0]);
        }
        beams.push_back(b);
      }
    const auto trapezoid2 = [&](double k) {  // |sum_j t_j e^{ikj}|^2, t = (1/2, 1, .., 1/2) / os
      Cd s = 0.5 * (1.0 + std::exp(Cd(0, k * os)));
      for (int j = 1; j < os; ++j) s += std::exp(Cd(0, k * j));
      return std::norm(s / double(os));
    };
    const auto block = [&](double kx, double ky) {
      Eigen::MatrixXcd b = Eigen::MatrixXcd::Zero(L, L);
      for (const Beam& beam : beams) {
        const double g2 = (4 * std::pow(std::sin(0.5 * kx * os), 2) * trapezoid2(ky) +
                           4 * std::pow(std::sin(0.5 * ky * os), 2) * trapezoid2(kx)) /
                          (beam.pitch * beam.pitch);
        Eigen::VectorXcd h(L);
        for (int l = 0; l < L; ++l) h[l] = std::exp(Cd(0, kx * beam.sx[l] + ky * beam.sy[l]));
        b += beam.weight * g2 * h.conjugate() * h.transpose();
      }
      const double lap = 4 * std::pow(std::sin(0.5 * kx), 2) + 4 * std::pow(std::sin(0.5 * ky), 2);
      for (int l = 0; l < L; ++l) {
        const double a = laplacian_scale(g.r0_m(), g.layers()[l].cn2_fraction, g.grids()[l].dx);
        b(l, l) += a * a * (lap * lap + g.epsilon());
      }
      return b;
    };
    const double two_pi = 2 * std::acos(-1.0);
    Vec<double> want = Vec<double>::Zero(fd.rows());
    for (int q = 0; q < ny; ++q)
      for (int p = 0; p < nxc; ++p) {
        const int qs = q < (ny + 1) / 2 ? q : q - ny;
        const double kx = two_pi * p / nx, ky = two_pi * qs / ny;
        const bool mirrored = (p == 0 || 2 * p == nx) && qs < 0;
        const Eigen::MatrixXcd b = mirrored ? block(kx, -ky).conjugate().eval() : block(kx, ky);
        Eigen::VectorXcd rk(L);  // F P r at k
        for (int l = 0; l < L; ++l) {
          const Grid& grid = g.grids()[l];
          rk[l] = 0;
          for (int j = 0; j < grid.ny; ++j)
            for (int i = 0; i < grid.nx; ++i)
              rk[l] += r[first[l] + Index(j) * grid.nx + i] *
                       std::exp(Cd(0, -two_pi * (double(p) * i / nx + double(q) * j / ny)));
        }
        const Eigen::VectorXcd zk = b.ldlt().solve(rk);
        const double weight = (p == 0 || 2 * p == nx ? 1.0 : 2.0) / (double(nx) * ny);
        for (int l = 0; l < L; ++l) {
          const Grid& grid = g.grids()[l];
          for (int j = 0; j < grid.ny; ++j)
            for (int i = 0; i < grid.nx; ++i)
              want[first[l] + Index(j) * grid.nx + i] +=
                  weight *
                  (zk[l] * std::exp(Cd(0, two_pi * (double(p) * i / nx + double(q) * j / ny))))
                      .real();
        }
      }
    // Measured: 2.6e-8 (double, factors stored in float) and 6e-7 to 9e-6 (float, unit values
    // in half precision). In double, leaving out the mirroring above gives 5.7e-7, and 1% off
    // one layer's value at one frequency 3.7e-6.
    const double err = (z.template cast<double>() - want).norm() / want.norm();
    EXPECT_LE(err, sizeof(T) == 8 ? 1e-7 : 5e-5)
        << "oversampling " << os << ", FFT grid " << nx << " x " << ny;
  }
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
  const Grid& grid = g.grids()[0];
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
