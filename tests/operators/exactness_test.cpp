// Exactness against analytic results: planes through the ray tracing (with the cone effect),
// quadratic phases through the Fried gradient, and the frozen-flow shift as a translation.
#include <gtest/gtest.h>

#include "operators/ray_trace.hpp"
#include "operators/sh_gradient.hpp"
#include "tests/support/dot_test.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

// Fills layer l of x with the plane c0 + cx X + cy Y (X, Y in metres on the layer).
void fill_plane(const SystemGeometry& g, int l, double c0, double cx, double cy, Vec<double>& x) {
  x.setZero(g.n_unknowns());
  const Grid& grid = g.grids()[l];
  for (int j = 0; j < grid.ny; ++j)
    for (int i = 0; i < grid.nx; ++i)
      x[g.layer_offset(l) + j * grid.nx + i] = c0 + cx * grid.x(i) + cy * grid.y(j);
}

TEST(Exactness, PlaneOnAnyLayerIsInterpolatedExactly) {
  for (int os : {1, 2}) {
    const SystemGeometry g =
        test::small_geometry({"reconstruction.oversampling=" + std::to_string(os)});
    for (int l = 0; l < g.n_layers(); ++l) {
      Vec<double> x;
      fill_plane(g, l, 0.3, 1.7e-6, -0.9e-6, x);
      for (int w = 0; w < g.n_wfs(); ++w) {
        for (int k = 0; k < g.n_offsets(); ++k) {
          const Layer& layer = g.layers()[l];
          const GuideStar& star = g.wfs()[w].star;
          const double tau = g.offset_s(k);
          const Grid nodes = g.wfs()[w].nodes(os);
          const RayTrace<double> h(g, nodes, star, tau);
          Vec<double> phase(h.rows());
          h.apply(x, phase);
          const double cone = star.cone(layer.altitude_m);
          for (int j = 0; j < nodes.ny; ++j) {
            for (int i = 0; i < nodes.nx; ++i) {
              const double px = nodes.x(i) * cone + layer.altitude_m * star.direction.x_rad +
                                layer.wind_x_ms * tau;
              const double py = nodes.y(j) * cone + layer.altitude_m * star.direction.y_rad +
                                layer.wind_y_ms * tau;
              const double expect = 0.3 + 1.7e-6 * px - 0.9e-6 * py;
              ASSERT_NEAR(phase[j * nodes.nx + i], expect, 1e-14)
                  << "layer " << l << " wfs " << w << " node " << i << "," << j;
            }
          }
          // The slopes of a plane: its gradient, scaled by the cone factor for an LGS.
          const ShGradient<double> grad(g.wfs()[w], os);
          Vec<double> s(grad.rows());
          grad.apply(phase, s);
          const Index nv = g.wfs()[w].n_valid();
          for (Index v = 0; v < nv; ++v) {
            ASSERT_NEAR(s[v], 1.7e-6 * cone, 1e-14);
            ASSERT_NEAR(s[nv + v], -0.9e-6 * cone, 1e-14);
          }
          if (star.is_lgs() && layer.altitude_m > 0) {
            EXPECT_LT(cone, 1.0);
          }
        }
      }
    }
  }
}

TEST(Exactness, QuadraticPhaseGivesAnalyticFriedSlopes) {
  // For phi = a x^2 + b xy + c y^2 the subaperture-averaged gradient equals the gradient at
  // the subaperture centre: (2a xc + b yc, b xc + 2c yc), for any oversampling.
  const double a = 0.7, b = -0.4, c = 0.25;
  for (int os : {1, 2, 3}) {
    const SystemGeometry g =
        test::small_geometry({"reconstruction.oversampling=" + std::to_string(os)});
    const Wfs& w = g.wfs()[0];
    const Grid nodes = w.nodes(os);
    Vec<double> phase(nodes.size());
    for (int j = 0; j < nodes.ny; ++j)
      for (int i = 0; i < nodes.nx; ++i) {
        const double x = nodes.x(i), y = nodes.y(j);
        phase[j * nodes.nx + i] = a * x * x + b * x * y + c * y * y;
      }
    const ShGradient<double> grad(w, os);
    Vec<double> s(grad.rows());
    grad.apply(phase, s);
    for (int v = 0; v < w.n_valid(); ++v) {
      const int si = w.valid_index[v] % w.n_subap, sj = w.valid_index[v] / w.n_subap;
      const double xc = nodes.x0 + (si + 0.5) * w.pitch_m;
      const double yc = nodes.y0 + (sj + 0.5) * w.pitch_m;
      EXPECT_NEAR(s[v], 2 * a * xc + b * yc, 1e-12) << "os " << os;
      EXPECT_NEAR(s[w.n_valid() + v], b * xc + 2 * c * yc, 1e-12) << "os " << os;
    }
  }
}

// At oversampling 1, G and G^T work on runs of consecutive subapertures: against the Fried
// formula applied subaperture by subaperture, on a mask whose runs are broken by holes (and
// runs of one), for a random phase and random slopes.
TEST(Exactness, FriedGradientByRunsIsTheFormulaSubapertureBySubaperture) {
  const SystemGeometry g =
      test::small_geometry({"wfs.0.valid_subapertures=['0110','1011','1111','0101']"});
  const Wfs& w = g.wfs()[0];
  const ShGradient<double> grad(w, 1);
  const int side = w.n_subap + 1;
  const Index nv = w.n_valid();
  const Vec<double> phase = Vec<double>::Random(grad.cols());
  const Vec<double> slopes = Vec<double>::Random(grad.rows());
  Vec<double> s(grad.rows()), adj(grad.cols());
  grad.apply(phase, s);
  grad.apply_adjoint(slopes, adj);
  Vec<double> adj_expect = Vec<double>::Zero(grad.cols());
  const double h = 0.5 / w.pitch_m;
  for (Index v = 0; v < nv; ++v) {
    const int i = w.valid_index[v] % w.n_subap, j = w.valid_index[v] / w.n_subap;
    const Index p00 = Index(j) * side + i, p10 = p00 + 1, p01 = p00 + side, p11 = p01 + 1;
    EXPECT_NEAR(s[v], h * (phase[p10] + phase[p11] - phase[p00] - phase[p01]), 1e-14);
    EXPECT_NEAR(s[nv + v], h * (phase[p01] + phase[p11] - phase[p00] - phase[p10]), 1e-14);
    const double gx = slopes[v], gy = slopes[nv + v];
    adj_expect[p10] += h * (gx - gy);
    adj_expect[p11] += h * (gx + gy);
    adj_expect[p00] -= h * (gx + gy);
    adj_expect[p01] -= h * (gx - gy);
  }
  for (Index n = 0; n < grad.cols(); ++n) EXPECT_NEAR(adj[n], adj_expect[n], 1e-14) << n;
}

// At oversampling 2 and 3 G^T by runs (a gather) is the transpose of the edge rule written
// subaperture by subaperture, on a mask with holes and runs of one subaperture.
TEST(Exactness, EdgeRuleAdjointByRunsIsTheScatterSubapertureBySubaperture) {
  for (int os : {2, 3}) {
    const SystemGeometry g =
        test::small_geometry({"wfs.0.valid_subapertures=['0110','1011','1111','0101']",
                              "reconstruction.oversampling=" + std::to_string(os)});
    const Wfs& w = g.wfs()[0];
    const ShGradient<double> grad(w, os);
    const int side = w.n_subap * os + 1;
    const Index nv = w.n_valid();
    const Vec<double> slopes = Vec<double>::Random(grad.rows());
    Vec<double> adj(grad.cols());
    grad.apply_adjoint(slopes, adj);
    std::vector<double> t(std::size_t(os) + 1, 1.0 / os);
    t.front() = t.back() = 0.5 / os;
    Vec<double> expect = Vec<double>::Zero(grad.cols());
    for (Index v = 0; v < nv; ++v) {
      const int i = w.valid_index[v] % w.n_subap, j = w.valid_index[v] / w.n_subap;
      const Index c = Index(j) * os * side + Index(i) * os;
      const double gx = slopes[v] / w.pitch_m, gy = slopes[nv + v] / w.pitch_m;
      for (int k = 0; k <= os; ++k) {
        expect[c + k * side + os] += t[std::size_t(k)] * gx;
        expect[c + k * side] -= t[std::size_t(k)] * gx;
        expect[c + os * side + k] += t[std::size_t(k)] * gy;
        expect[c + k] -= t[std::size_t(k)] * gy;
      }
    }
    for (Index n = 0; n < grad.cols(); ++n)
      EXPECT_NEAR(adj[n], expect[n], 1e-12) << os << ", " << n;
    EXPECT_GT(expect.norm(), 1.0);
  }
}

// With a pupil amplitude map a slope is the light-weighted mean of the cells' gradients. For
// phi = x^2 / 2 + y^2 / 2 a cell's Fried gradient is exactly its centre, so the slopes are
// the centroid of the light over the cells (the weights' own definition), and a uniform map
// gives the edge rule, exactly; at oversampling 1 the map changes nothing.
TEST(Exactness, AmplitudeWeightedSlopesAreTheLightCentroid) {
  for (int os : {1, 2, 3}) {
    // The same valid subapertures for all three (the threshold rule would take a map's light).
    const std::string oversampling = "reconstruction.oversampling=" + std::to_string(os);
    const std::string valid = "wfs.0.valid_subapertures=['0110','1111','1111','0111']";
    const SystemGeometry plain = test::small_geometry({oversampling, valid});
    const SystemGeometry lit = test::small_geometry(
        {oversampling, valid, test::amplitude_override("wfs.0.pupil_amplitude", 4, 5)});
    const SystemGeometry uniform = test::small_geometry(
        {oversampling, valid, "wfs.0.pupil_amplitude=[[1,1,1,1],[1,1,1,1],[1,1,1,1],[1,1,1,1]]"});
    const Wfs& w = lit.wfs()[0];
    ASSERT_EQ(w.valid_index, plain.wfs()[0].valid_index);
    const Grid nodes = w.nodes(os);
    Vec<double> phase(nodes.size()), random = Vec<double>::Random(nodes.size());
    for (int j = 0; j < nodes.ny; ++j)
      for (int i = 0; i < nodes.nx; ++i)
        phase[j * nodes.nx + i] = 0.5 * (nodes.x(i) * nodes.x(i) + nodes.y(j) * nodes.y(j));
    const ShGradient<double> grad(w, os), edge(plain.wfs()[0], os), flat(uniform.wfs()[0], os);
    Vec<double> s(grad.rows()), s_edge(grad.rows()), s_flat(grad.rows());
    grad.apply(phase, s);
    const std::vector<double> cells = gradient_cell_weights(w, os);
    const double h = w.pitch_m / os;
    bool differs = false;
    for (int v = 0; v < w.n_valid(); ++v) {
      const int si = w.valid_index[v] % w.n_subap, sj = w.valid_index[v] / w.n_subap;
      double xc = 0, yc = 0;
      for (int b = 0; b < os; ++b)
        for (int a = 0; a < os; ++a) {
          xc += cells[std::size_t(v) * os * os + b * os + a] * (nodes.x0 + (si * os + a + 0.5) * h);
          yc += cells[std::size_t(v) * os * os + b * os + a] * (nodes.y0 + (sj * os + b + 0.5) * h);
        }
      EXPECT_NEAR(s[v], xc, 1e-12) << "os " << os;
      EXPECT_NEAR(s[w.n_valid() + v], yc, 1e-12) << "os " << os;
      const double centre = nodes.x0 + (si + 0.5) * w.pitch_m;
      if (std::abs(xc - centre) > 1e-3 * w.pitch_m) differs = true;
    }
    EXPECT_EQ(differs, os > 1);  // the map moves the centroids only where cells resolve it
    grad.apply(random, s);
    edge.apply(random, s_edge);
    flat.apply(random, s_flat);
    EXPECT_LE((s_flat - s_edge).norm(), 1e-13 * s_edge.norm()) << "os " << os;
    if (os == 1)
      EXPECT_LE((s - s_edge).norm(), 1e-13 * s_edge.norm());
    else
      EXPECT_GT((s - s_edge).norm(), 1e-3 * s_edge.norm());
  }
}

TEST(Exactness, FrozenFlowShiftIsATranslation) {
  // Wind moving the pattern by exactly (2, -1) grid cells over the offset: H^tau x must equal
  // H^0 of x translated by (2, -1) cells, for a random pattern.
  const SystemGeometry calm = test::small_geometry();
  const double tau = calm.offset_s(1);
  const double dx = calm.dx_m();
  GeometryConfig c = calm.config();
  for (Layer& layer : c.layers) {
    layer.wind_x_ms = 2.0 * dx / tau;
    layer.wind_y_ms = -1.0 * dx / tau;
  }
  const SystemGeometry g(std::move(c));
  const Vec<double> x = test::random_vector<double>(g.n_unknowns(), 42);
  Vec<double> shifted = Vec<double>::Zero(g.n_unknowns());
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i)
        if (i + 2 < grid.nx && j - 1 >= 0)
          shifted[g.layer_offset(l) + j * grid.nx + i] =
              x[g.layer_offset(l) + (j - 1) * grid.nx + i + 2];
  }
  for (int w = 0; w < g.n_wfs(); ++w) {
    const Grid nodes = g.wfs()[w].nodes(1);
    const RayTrace<double> now(g, nodes, g.wfs()[w].star, 0.0);
    const RayTrace<double> past(g, nodes, g.wfs()[w].star, tau);
    Vec<double> a(nodes.size()), b(nodes.size());
    past.apply(x, a);
    now.apply(shifted, b);
    EXPECT_LE((a - b).lpNorm<Eigen::Infinity>(), 1e-9 * a.lpNorm<Eigen::Infinity>()) << "wfs " << w;
  }
}

// trace_all splits the node rows of several rays over the threads: each output is the ray's
// own apply, bit for bit, whatever the thread count.
TEST(Exactness, TracingAllRaysByRowBlocksIsEachRaysApply) {
  const SystemGeometry g = test::small_geometry({"reconstruction.oversampling=2"});
  const Grid nodes = g.wfs()[0].nodes(g.oversampling());
  std::vector<RayTrace<double>> rays;
  for (const Wfs& w : g.wfs()) rays.emplace_back(g, nodes, w.star, 0.01);
  const Vec<double> x = Vec<double>::Random(g.n_unknowns());
  for (int threads : {1, 2, 3}) {
    std::vector<Vec<double>> out(rays.size(), Vec<double>::Constant(nodes.size(), 7.0));
    trace_all(rays, x, out, threads);
    for (std::size_t k = 0; k < rays.size(); ++k) {
      Vec<double> one(nodes.size());
      rays[k].apply(x, one);
      EXPECT_EQ(out[k], one) << "ray " << k << ", " << threads << " threads";
    }
  }
}

}  // namespace
}  // namespace tomo
