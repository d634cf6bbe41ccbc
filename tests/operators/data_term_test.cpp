// The data term D = M^T C^-1 M and b = M^T C^-1 s for one frame's weights: symmetric, equal
// to the product of its pieces with masked weights and inactive beams, and reading the
// weights at every apply (a driver's change of them between frames takes effect); b from each
// beam's own slopes; the frame weights' short cut for a frame that kept everything.
#include "operators/data_term.hpp"

#include <gtest/gtest.h>

#include "operators/linear_operator.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// Weights with some subapertures dropped and beam `inactive` left out.
FrameWeights<double> masked_weights(const SystemGeometry& g, int inactive) {
  FrameWeights<double> base(g), w(g);
  for (int b = 0; b < w.n_beams(); ++b) {
    const int wfs = b % g.n_wfs();
    std::vector<unsigned char> keep(std::size_t(g.wfs()[wfs].n_valid()), 1);
    keep[std::size_t(b) % keep.size()] = 0;
    keep[(std::size_t(b) * 5 + 1) % keep.size()] = 0;
    w.assign_masked(b, base, keep.data());
  }
  w.set_active(inactive, false);
  return w;
}

// M^T W M written out from the plain model and the weights, beam by beam.
Mat<double> dense_data_term(const SystemGeometry& g, const FrameWeights<double>& w) {
  const ForwardModel<double> m(g, 1);
  const Mat<double> dm = to_dense(m);
  Mat<double> wm = Mat<double>::Zero(dm.rows(), dm.rows());
  for (int b = 0; b < m.n_beams(); ++b) {
    if (!w.active(b)) continue;
    const Index off = m.beam_slope_offset(b), n = w.weight(b).rows();
    wm.block(off, off, n, n) = to_dense(w.weight(b));
  }
  return dm.transpose() * wm * dm;
}

class DataTermTest : public ::testing::TestWithParam<std::vector<std::string>> {};

// D is its own adjoint: the dot-product test checks that D is symmetric.
TEST_P(DataTermTest, IsSymmetric) {
  const SystemGeometry g = test::small_geometry(GetParam());
  const FrameWeights<double> w = masked_weights(g, 1);
  EXPECT_LE(test::dot_test_mismatch(DataTerm<double>(g, w, 2)), test::dot_tolerance<double>());
  const FrameWeights<float> wf(g);
  EXPECT_LE(test::dot_test_mismatch(DataTerm<float>(g, wf, 2)), test::dot_tolerance<float>());
}

TEST_P(DataTermTest, EqualsTheProductOfItsPiecesWithMaskedWeights) {
  const SystemGeometry g = test::small_geometry(GetParam());
  const FrameWeights<double> w = masked_weights(g, g.n_wfs());  // a past-frame beam left out
  const DataTerm<double> d(g, w, 2);
  const Mat<double> expect = dense_data_term(g, w);
  const Mat<double> got = to_dense(d);
  EXPECT_LE((got - expect).norm(), 1e-12 * expect.norm());
  // b = M^T W s.
  const ForwardModel<double> m(g, 1);
  const Vec<double> s = test::random_vector<double>(m.rows(), 4);
  Vec<double> b(d.cols()), ws = Vec<double>::Zero(m.rows()), mt(d.cols());
  d.rhs(s, b);
  for (int k = 0; k < m.n_beams(); ++k)
    if (w.active(k))
      w.weight(k).apply(s.data() + m.beam_slope_offset(k), ws.data() + m.beam_slope_offset(k));
  m.apply_adjoint(ws, mt);
  EXPECT_LE((b - mt).norm(), 1e-12 * mt.norm());
  // From each beam's own slopes, as a driver passes them: the same b, bit for bit.
  std::vector<Vec<double>> own;
  std::vector<const double*> ptr;
  for (int k = 0; k < m.n_beams(); ++k)
    own.push_back(s.segment(m.beam_slope_offset(k), m.gradient(m.beam_wfs(k)).rows()));
  for (const Vec<double>& o : own) ptr.push_back(o.data());
  Vec<double> b2(d.cols());
  d.rhs(ptr.data(), b2);
  EXPECT_EQ(b2, b);
}

TEST_P(DataTermTest, ReadsTheWeightsAtEveryApply) {
  const SystemGeometry g = test::small_geometry(GetParam());
  FrameWeights<double> w(g);
  const DataTerm<double> d(g, w, 2);
  const Vec<double> x = test::random_vector<double>(d.cols(), 7);
  Vec<double> all(d.cols()), fewer(d.cols());
  d.apply(x, all);
  for (int b = 0; b < w.n_beams(); b += 2) w.set_active(b, false);
  d.apply(x, fewer);
  const Mat<double> expect = dense_data_term(g, w);
  EXPECT_LE((fewer - expect * x).norm(), 1e-12 * (expect * x).norm());
  EXPECT_GT((all - fewer).norm(), 1e-3 * all.norm());
}

// assign_masked's short cut for a frame that kept everything: the weights are base's, the
// same as the full pass leaves them, and a change is reported exactly when one happened.
TEST(FrameWeights, AllKeptLeavesBasesWeightsAsTheFullPassDoes) {
  const SystemGeometry g = test::small_geometry();
  const FrameWeights<double> base(g);
  const int b = 1;
  const Index nv = g.wfs()[b % g.n_wfs()].n_valid();
  const std::vector<unsigned char> all(std::size_t(nv), 1);
  std::vector<unsigned char> some = all;
  some[2] = 0;
  const Vec<double> s = test::random_vector<double>(2 * nv, 3);
  auto weighted = [&](const FrameWeights<double>& w) {
    Vec<double> out(2 * nv);
    w.weight(b).apply(s, out);
    return out;
  };
  const Vec<double> unmasked = weighted(base);
  FrameWeights<double> w(g);
  EXPECT_TRUE(w.assign_masked(b, base, some.data()));
  EXPECT_NE(weighted(w), unmasked);
  EXPECT_TRUE(w.assign_masked(b, base, all.data(), true));  // back to base: a change
  EXPECT_EQ(weighted(w), unmasked);
  EXPECT_FALSE(w.assign_masked(b, base, all.data(), true));  // the short cut: no change
  EXPECT_EQ(weighted(w), unmasked);
  EXPECT_TRUE(w.assign_masked(b, base, some.data()));
  EXPECT_TRUE(w.assign_masked(b, base, all.data(), true));
  EXPECT_EQ(weighted(w), unmasked);
  // An edit through weight() takes the beam off the short cut.
  w.weight(b).set_block(0, 0.0, 0.0, 0.0);
  EXPECT_TRUE(w.assign_masked(b, base, all.data(), true));
  EXPECT_EQ(weighted(w), unmasked);
  // An inactive beam is made active again, and that is a change.
  w.set_active(b, false);
  EXPECT_TRUE(w.assign_masked(b, base, all.data(), true));
  EXPECT_TRUE(w.active(b));
}

TEST(DataTerm, RefusesWeightsOfAnotherGeometry) {
  const SystemGeometry g = test::small_geometry();
  const FrameWeights<double> single(test::small_geometry({"time_offsets.dt_s=[]"}));
  EXPECT_THROW(DataTerm<double>(g, single), std::invalid_argument);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, DataTermTest,
    ::testing::Values(std::vector<std::string>{}, std::vector<std::string>{"time_offsets.dt_s=[]"},
                      std::vector<std::string>{"reconstruction.oversampling=2"}));

}  // namespace
}  // namespace tomo
