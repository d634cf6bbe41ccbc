// The warm start: the advection of the layers by the wind (whole cells, seen nodes only) and
// the starts WarmStarter prepares (zero, the previous solution, the advected one with its
// exact residual and an energy never above the previous solution's).
#include "engine/warm_start.hpp"

#include <gtest/gtest.h>

#include "operators/forward_model.hpp"
#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// The advected warm start moves each layer with its wind, in whole cells once the
// accumulated displacement passes half a cell (warm_start.hpp).
TEST(Advection, MovesEachLayerByWholeCellsWithItsWind) {
  const SystemGeometry calm = test::small_geometry({"time_offsets.dt_s=[]"});
  const double dt = 1.0 / calm.frame_rate_hz();
  // Layer 0: 0.35 cells per frame along +x; layer 1: 0.65 cells per frame along -y (on the
  // same grids).
  GeometryConfig c = calm.config();
  c.layers[0].wind_x_ms = 0.35 * calm.grids()[0].dx / dt;
  c.layers[0].wind_y_ms = 0.0;
  c.layers[1].wind_x_ms = 0.0;
  c.layers[1].wind_y_ms = -0.65 * calm.grids()[1].dx / dt;
  const SystemGeometry g(c, calm);
  Advection<double> adv(g);
  const Vec<double> x = test::random_vector<double>(g.n_unknowns(), 11);
  Vec<double> cur = x, next(x.size());
  for (int k = 0; k < 5; ++k) {
    adv.apply(cur.data(), next.data());
    cur = next;
  }
  // Accumulated displacement, frame by frame (a shift whenever it rounds to a whole cell):
  // layer 0: 0.35, 0.7 (shift) -> -0.3, 0.05, 0.4, 0.75 (shift): 2 cells along +x;
  // layer 1: 0.65 (shift) -> -0.35, 0.3, 0.95 (shift) -> -0.05, 0.6 (shift) -> -0.4, 0.25:
  // 3 cells along -y.
  for (int l = 0; l < 2; ++l) {
    const Grid& gr = g.grids()[l];
    const int di = l == 0 ? 2 : 0, dj = l == 0 ? 0 : -3;
    for (int j = 0; j < gr.ny; ++j)
      for (int i = 0; i < gr.nx; ++i) {
        const int is = i - di, js = j - dj;
        const double expect = (is < 0 || js < 0 || is >= gr.nx || js >= gr.ny)
                                  ? 0.0
                                  : x[g.layer_offset(l) + Index(js) * gr.nx + is];
        ASSERT_EQ(cur[g.layer_offset(l) + Index(j) * gr.nx + i], expect)
            << "layer " << l << " node " << i << "," << j;
      }
  }
}

// seen_by_wfs marks every node the WFS data depend on: a node it leaves unmarked has a zero
// column in the stacked forward model (all offsets), so only the regulariser acts there.
TEST(Advection, SeenByWfsCoversTheSupportOfTheForwardModel) {
  const SystemGeometry g = test::small_geometry({"science=[{x_arcsec: 0, y_arcsec: 60}]"});
  const std::vector<unsigned char> seen = seen_by_wfs(g);
  ASSERT_EQ(Index(seen.size()), g.n_unknowns());
  const Mat<double> m = to_dense(ForwardModel<double>(g, 1));
  Index unseen = 0, seen_with_data = 0;
  for (Index i = 0; i < g.n_unknowns(); ++i) {
    const bool data = m.col(i).cwiseAbs().maxCoeff() > 0;
    if (!seen[std::size_t(i)]) {
      ++unseen;
      EXPECT_FALSE(data) << "unknown " << i << " feeds the slopes but is not marked seen";
    } else if (data) {
      ++seen_with_data;
    }
  }
  // The off-axis science direction widens the grids beyond every WFS footprint.
  EXPECT_GT(unseen, 0);
  EXPECT_GT(seen_with_data, 0);
}

// With a mask, a node moves only when it and its source are seen; the others keep their
// previous value.
TEST(Advection, MovesOnlySeenNodesFromSeenSources) {
  const SystemGeometry calm = test::small_geometry({"time_offsets.dt_s=[]"});
  const double dt = 1.0 / calm.frame_rate_hz();
  GeometryConfig c = calm.config();
  for (Layer& layer : c.layers) {
    layer.wind_x_ms = -1.0 * calm.grids()[0].dx / dt;  // layer 0: one cell per frame along -x
    layer.wind_y_ms = 0.0;
  }
  const SystemGeometry g(c, calm);
  const Grid& gr = g.grids()[0];
  std::vector<unsigned char> seen(std::size_t(g.n_unknowns()), 1);
  for (int j = 0; j < gr.ny; ++j)  // layer 0: the right half unseen
    for (int i = gr.nx / 2; i < gr.nx; ++i) seen[std::size_t(Index(j) * gr.nx + i)] = 0;
  Advection<double> adv(g, seen);
  const Vec<double> x = test::random_vector<double>(g.n_unknowns(), 5);
  Vec<double> out(x.size());
  adv.apply(x.data(), out.data());
  // Wind along -x: out(i) = x(i + 1), for the seen nodes whose source i + 1 is seen.
  for (int j = 0; j < gr.ny; ++j)
    for (int i = 0; i < gr.nx; ++i) {
      const Index d = Index(j) * gr.nx + i;
      const bool moves = i + 1 < gr.nx / 2;
      EXPECT_EQ(out[d], moves ? x[d + 1] : x[d]) << "node " << i << "," << j;
    }
  EXPECT_THROW(Advection<double>(g, std::vector<unsigned char>(3, 1)), std::invalid_argument);
}

const std::vector<std::string> kWholeCells = {"atmosphere.layers.0.wind_speed_ms=100",
                                              "atmosphere.layers.0.wind_direction_deg=0",
                                              "atmosphere.layers.1.wind_speed_ms=200",
                                              "atmosphere.layers.1.wind_direction_deg=270"};

// The energy 1/2 x'Ax - b'x of the normal equations, and the A-norm error to their solution.
double energy(const NormalOperator<double>& a, const Vec<double>& b, const Vec<double>& x) {
  Vec<double> ax(x.size());
  a.apply(x, ax);
  return 0.5 * x.dot(ax) - b.dot(x);
}

TEST(WarmStarter, NoneStartsFromZeroAndPreviousInPlace) {
  const SystemGeometry g = test::small_geometry();
  const NormalOperator<double> a(g, 1);
  const Vec<double> b = test::random_vector<double>(a.cols(), 2);
  const Vec<double> x = test::random_vector<double>(a.cols(), 3);
  PcgWorkspace<double> ws(a.cols());

  WarmStarter<double> none(g, WarmStart::kNone);
  Vec<double> start = x;
  EXPECT_FALSE(none.prepare(a, b, x, start, ws));
  EXPECT_FALSE(none.in_place());
  EXPECT_EQ(start.cwiseAbs().maxCoeff(), 0.0);

  WarmStarter<double> previous(g, WarmStart::kPrevious);
  start.setConstant(7.0);
  EXPECT_FALSE(previous.prepare(a, b, x, start, ws));
  EXPECT_TRUE(previous.in_place());  // the solve runs on x itself; start is not touched
  EXPECT_EQ(start.minCoeff(), 7.0);
  EXPECT_EQ(start.maxCoeff(), 7.0);
}

// The advected start is x + beta (S x - x) with the beta that minimises the energy on that
// line: never above the energy of x, at or below that of S x, and its residual is exact.
TEST(WarmStarter, AdvectedStartLowersTheEnergyAndHandsOverItsResidual) {
  // Whole cells per frame (1 m cells at 100 Hz), so that S moves every layer at the first
  // frame: layer 0 by one cell along +x, layer 1 by two along -y.
  const SystemGeometry g = test::small_geometry(kWholeCells);
  ASSERT_EQ(g.grids()[0].dx, 1.0);
  ASSERT_EQ(g.grids()[1].dx, 1.0);
  const NormalOperator<double> a(g, 1);
  // b = A x_true, and x a shifted, perturbed copy of x_true: the advection can help.
  const Vec<double> x_true = test::random_vector<double>(a.cols(), 5);
  Vec<double> b(a.cols());
  a.apply(x_true, b);
  const Vec<double> x = x_true + 0.3 * test::random_vector<double>(a.cols(), 6);

  WarmStarter<double> warm(g, WarmStart::kAdvected);
  Vec<double> start(a.cols());
  PcgWorkspace<double> ws(a.cols());
  ASSERT_TRUE(warm.prepare(a, b, x, start, ws));
  EXPECT_LE(energy(a, b, start), energy(a, b, x) + 1e-12 * std::abs(energy(a, b, x)));

  // S x, by an Advection of its own (the same seen mask, the same first frame).
  Advection<double> adv(g, seen_by_wfs(g));
  Vec<double> sx(a.cols());
  adv.apply(x.data(), sx.data());
  EXPECT_LE(energy(a, b, start), energy(a, b, sx) + 1e-12 * std::abs(energy(a, b, sx)));
  // start lies on the segment from x to S x.
  const Vec<double> step = sx - x;
  const double beta = (start - x).dot(step) / step.squaredNorm();
  EXPECT_GE(beta, 0.0);
  EXPECT_LE(beta, 1.0);
  EXPECT_LE((start - (x + beta * step)).norm(), 1e-12 * start.norm());
  // ws.r = b - A start, as PCG takes it (residual_given).
  Vec<double> as(a.cols());
  a.apply(start, as);
  EXPECT_LE((ws.r - (b - as)).norm(), 1e-10 * b.norm());
}

// A step that only raises the energy is not taken: beta = 0, the start is the previous x.
TEST(WarmStarter, AdvectedStartKeepsThePreviousSolutionWhenTheStepDoesNotHelp) {
  const SystemGeometry g = test::small_geometry(kWholeCells);
  const NormalOperator<double> a(g, 1);
  const Vec<double> x = test::random_vector<double>(a.cols(), 8);
  Vec<double> b(a.cols());
  a.apply(x, b);  // x is the exact solution: any step raises the energy
  WarmStarter<double> warm(g, WarmStart::kAdvected);
  Vec<double> start(a.cols());
  PcgWorkspace<double> ws(a.cols());
  ASSERT_TRUE(warm.prepare(a, b, x, start, ws));
  EXPECT_LE((start - x).norm(), 1e-12 * x.norm());
  EXPECT_LE(ws.r.norm(), 1e-10 * b.norm());
}

}  // namespace
}  // namespace tomo
