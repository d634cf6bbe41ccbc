// An independent dense assembly of H, G, L and A from the geometry, written as plain loops
// over nodes and subapertures (not through the operators' apply), compared with the
// operators applied to unit vectors.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>

#include "operators/forward_model.hpp"
#include "operators/laplacian.hpp"
#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "tests/support/test_geometry.hpp"

namespace tomo {
namespace {

using Dense = Mat<double>;

// H for one beam: row = aperture node, column = unknown; bilinear weights at
// p = a (1 - h/H) + h theta + v tau on each layer.
Dense assemble_ray_trace(const SystemGeometry& g, const Wfs& w, double tau) {
  const int os = g.oversampling();
  const int side = w.n_subap * os + 1;
  const double da = w.pitch_m / os;
  Dense h = Dense::Zero(Index(side) * side, g.n_unknowns());
  for (int jn = 0; jn < side; ++jn) {
    for (int in = 0; in < side; ++in) {
      const double ax = -0.5 * w.n_subap * w.pitch_m + in * da;
      const double ay = -0.5 * w.n_subap * w.pitch_m + jn * da;
      for (int l = 0; l < g.n_layers(); ++l) {
        const Layer& layer = g.layers()[l];
        const Grid& grid = g.grids()[l];
        const double s = w.star.is_lgs() ? 1.0 - layer.altitude_m / w.star.range_m : 1.0;
        const double px =
            ax * s + layer.altitude_m * w.star.direction.x_rad + layer.wind_x_ms * tau;
        const double py =
            ay * s + layer.altitude_m * w.star.direction.y_rad + layer.wind_y_ms * tau;
        const double u = (px - grid.x0) / grid.dx, v = (py - grid.y0) / grid.dx;
        int iu = int(std::floor(u)), iv = int(std::floor(v));
        if (iu == grid.nx - 1) iu = grid.nx - 2;
        if (iv == grid.ny - 1) iv = grid.ny - 2;
        const double fu = u - iu, fv = v - iv;
        for (int dj = 0; dj < 2; ++dj)
          for (int di = 0; di < 2; ++di) {
            const double wgt = (di ? fu : 1 - fu) * (dj ? fv : 1 - fv);
            h(Index(jn) * side + in, g.layer_offset(l) + Index(iv + dj) * grid.nx + iu + di) += wgt;
          }
      }
    }
  }
  return h;
}

// G: the subaperture-averaged gradient (Fried for os = 1), x slopes then y slopes.
Dense assemble_gradient(const Wfs& w, int os) {
  const int side = w.n_subap * os + 1;
  const int nv = w.n_valid();
  Dense gmat = Dense::Zero(2 * nv, Index(side) * side);
  for (int v = 0; v < nv; ++v) {
    const int i0 = (w.valid_index[v] % w.n_subap) * os;
    const int j0 = (w.valid_index[v] / w.n_subap) * os;
    for (int k = 0; k <= os; ++k) {
      const double t = (k == 0 || k == os ? 0.5 : 1.0) / os / w.pitch_m;
      gmat(v, Index(j0 + k) * side + i0 + os) += t;
      gmat(v, Index(j0 + k) * side + i0) -= t;
      gmat(nv + v, Index(j0 + os) * side + i0 + k) += t;
      gmat(nv + v, Index(j0) * side + i0 + k) -= t;
    }
  }
  return gmat;
}

// L: alpha_l times the graph Laplacian of each layer's grid.
Dense assemble_laplacian(const SystemGeometry& g) {
  Dense lap = Dense::Zero(g.n_unknowns(), g.n_unknowns());
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    const double alpha = laplacian_scale(g.r0_m(), g.layers()[l].cn2_fraction, grid.dx);
    const Index off = g.layer_offset(l);
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i) {
        const Index row = off + Index(j) * grid.nx + i;
        const int di[4] = {-1, 1, 0, 0}, dj[4] = {0, 0, -1, 1};
        for (int n = 0; n < 4; ++n) {
          const int ii = i + di[n], jj = j + dj[n];
          if (ii < 0 || jj < 0 || ii >= grid.nx || jj >= grid.ny) continue;
          lap(row, off + Index(jj) * grid.nx + ii) += alpha;
          lap(row, row) -= alpha;
        }
      }
  }
  return lap;
}

double rel_diff(const Dense& a, const Dense& b) { return (a - b).norm() / b.norm(); }

class DenseAssembly : public ::testing::TestWithParam<std::vector<std::string>> {};

TEST_P(DenseAssembly, OperatorsMatchPlainLoops) {
  const SystemGeometry g = test::small_geometry(GetParam());
  const int os = g.oversampling();
  const ForwardModel<double> model(g, 2);
  // The stacked model, beam by beam, and the weighted normal matrix built from the pieces.
  Dense m_dense = Dense::Zero(model.rows(), model.cols());
  Dense w_dense = Dense::Zero(model.rows(), model.rows());
  for (int k = 0; k < g.n_offsets(); ++k) {
    for (int w = 0; w < g.n_wfs(); ++w) {
      const int beam = k * g.n_wfs() + w;
      const Dense h = assemble_ray_trace(g, g.wfs()[w], g.offset_s(k));
      const Dense gr = assemble_gradient(g.wfs()[w], os);
      EXPECT_LE(rel_diff(to_dense(model.ray(beam)), h), 1e-12) << "H beam " << beam;
      EXPECT_LE(rel_diff(to_dense(model.gradient(w)), gr), 1e-12) << "G wfs " << w;
      const Index row = k * g.n_slopes() + g.wfs_slope_offset(w);
      m_dense.block(row, 0, gr.rows(), h.cols()) = gr * h;
      // C^-1: the inverse of the 2x2 covariance of each subaperture's (sx, sy), which sit
      // n_valid apart (sigma^-2 I for isotropic noise; full blocks for elongated spots).
      const Wfs& wfs = g.wfs()[w];
      const int nv = wfs.n_valid();
      for (int sub = 0; sub < nv; ++sub) {
        const SlopeCovariance c = wfs.covariance(sub);
        Eigen::Matrix2d block;
        block << c.xx, c.xy, c.xy, c.yy;
        const Eigen::Matrix2d inv = block.inverse();
        const Index x = row + sub, y = row + nv + sub;
        w_dense(x, x) = inv(0, 0);
        w_dense(x, y) = inv(0, 1);
        w_dense(y, x) = inv(1, 0);
        w_dense(y, y) = inv(1, 1);
      }
    }
  }
  EXPECT_LE(rel_diff(to_dense(model), m_dense), 1e-12);

  const Dense lap = assemble_laplacian(g);
  const Laplacian<double> reg(g);
  EXPECT_LE(rel_diff(to_dense(reg), lap), 1e-12);

  Dense a_dense = m_dense.transpose() * w_dense * m_dense + lap.transpose() * lap;
  for (int l = 0; l < g.n_layers(); ++l) {
    const double alpha = laplacian_scale(g.r0_m(), g.layers()[l].cn2_fraction, g.grids()[l].dx);
    a_dense.diagonal().segment(g.layer_offset(l), g.grids()[l].size()).array() +=
        g.epsilon() * alpha * alpha;
  }
  const NormalOperator<double> a(g, 2);
  EXPECT_LE(rel_diff(to_dense(a), a_dense), 1e-12);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, DenseAssembly,
    ::testing::Values(std::vector<std::string>{},
                      std::vector<std::string>{"reconstruction.oversampling=2"},
                      test::kConeCoordinates,
                      // elongated spots on the LGS (full 2x2 blocks)
                      std::vector<std::string>{"wfs.2.noise={photons: 700, read_noise_e: 3, "
                                               "window_pixels: 8, elongation: "
                                               "{sodium_altitude_km: 20, sodium_half_width_km: "
                                               "1, launch_x_m: 1.5, launch_y_m: 0.5}}"}));

}  // namespace
}  // namespace tomo
