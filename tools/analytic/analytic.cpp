#include "tools/analytic/analytic.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "core/config.hpp"
#include "core/turbulence.hpp"
#include "operators/forward_model.hpp"
#include "operators/linear_operator.hpp"
#include "operators/normal_operator.hpp"
#include "operators/ray_trace.hpp"

namespace tomo {

Index LayerBlocks::size() const {
  return blocks.empty() ? 0 : offsets.back() + blocks.back().rows();
}

void LayerBlocks::multiply(const Mat<double>& in, Mat<double>& out) const {
  out.resize(in.rows(), in.cols());
  for (std::size_t l = 0; l < blocks.size(); ++l) {
    const Index n = blocks[l].rows();
    out.middleRows(offsets[l], n).noalias() = blocks[l] * in.middleRows(offsets[l], n);
  }
}

Mat<double> LayerBlocks::to_dense() const {
  Mat<double> s = Mat<double>::Zero(size(), size());
  for (std::size_t l = 0; l < blocks.size(); ++l)
    s.block(offsets[l], offsets[l], blocks[l].rows(), blocks[l].cols()) = blocks[l];
  return s;
}

LayerBlocks layer_covariance(const SystemGeometry& g) {
  LayerBlocks s;
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    // The covariance depends on the node separation (di, dj) only: tabulate it once.
    Mat<double> table(grid.nx, grid.ny);
    for (int dj = 0; dj < grid.ny; ++dj)
      for (int di = 0; di < grid.nx; ++di)
        table(di, dj) = von_karman_covariance(std::hypot(di * grid.dx, dj * grid.dx), g.r0_m(),
                                              g.outer_scale_m(), g.layers()[l].cn2_fraction);
    const Index n = grid.size();
    Mat<double> c(n, n);
    for (Index q = 0; q < n; ++q) {
      const Index iq = q % grid.nx, jq = q / grid.nx;
      for (Index p = 0; p < n; ++p) {
        const Index ip = p % grid.nx, jp = p / grid.nx;
        c(p, q) = table(std::abs(ip - iq), std::abs(jp - jq));
      }
    }
    s.offsets.push_back(g.layer_offset(l));
    s.blocks.push_back(std::move(c));
  }
  return s;
}

LayerBlocks inverse(const LayerBlocks& s) {
  LayerBlocks inv;
  inv.offsets = s.offsets;
  for (std::size_t l = 0; l < s.blocks.size(); ++l) {
    Eigen::LLT<Mat<double>> llt(s.blocks[l]);
    if (llt.info() != Eigen::Success)
      throw std::runtime_error("analytic: the covariance of layer " + std::to_string(l) +
                               " is not positive definite");
    Mat<double> b = llt.solve(Mat<double>::Identity(s.blocks[l].rows(), s.blocks[l].cols()));
    inv.blocks.push_back(0.5 * (b + b.transpose()));
  }
  return inv;
}

// ---------------------------------------------------------------------------------------------
// Science projection

ApertureNodes aperture_nodes(const SystemGeometry& g) {
  ApertureNodes a;
  a.grid = g.wfs().at(0).nodes(g.oversampling());
  const double r_out = 0.5 * g.telescope().diameter_m + 1e-9;
  const double r_in = 0.5 * g.telescope().obstruction_m - 1e-9;
  for (int j = 0; j < a.grid.ny; ++j) {
    for (int i = 0; i < a.grid.nx; ++i) {
      const double r = std::hypot(a.grid.x(i), a.grid.y(j));
      if (r <= r_out && r >= r_in) a.inside.push_back(Index(j) * a.grid.nx + i);
    }
  }
  return a;
}

Mat<double> ptt_removal(const ApertureNodes& nodes) {
  const Index n = nodes.size();
  Mat<double> z(n, 3);
  for (Index k = 0; k < n; ++k) {
    const Index p = nodes.inside[k];
    z(k, 0) = 1.0;
    z(k, 1) = nodes.grid.x(static_cast<int>(p % nodes.grid.nx));
    z(k, 2) = nodes.grid.y(static_cast<int>(p / nodes.grid.nx));
  }
  const Mat<double> ztz = z.transpose() * z;
  const Mat<double> fit = ztz.ldlt().solve(z.transpose());  // (Z^T Z)^-1 Z^T
  Mat<double> t = Mat<double>::Identity(n, n);
  t.noalias() -= z * fit;
  return 0.5 * (t + t.transpose());
}

namespace {

// The matrix-free operators run on one thread here: a dense assembly is n single applications,
// each far too small to pay for an OpenMP region (with threads, the barriers cost more than the
// work, and far more on a loaded machine). The dense algebra (Eigen) uses the threads.
constexpr int kOperatorThreads = 1;

// B^T = H_k^T T (n x N) for direction d.
Mat<double> science_operator_transposed(const SystemGeometry& g, const ApertureNodes& nodes,
                                        const Mat<double>& t, const Direction& d) {
  GuideStar star;
  star.direction = d;  // range infinite: NGS geometry
  const RayTrace<double> ray(g, nodes.grid, star, 0.0);
  const Mat<double> ht = to_dense_adjoint(ray);  // n x all nodes
  Mat<double> x(ht.rows(), nodes.size());
  for (Index k = 0; k < nodes.size(); ++k) x.col(k) = ht.col(nodes.inside[k]);
  return x * t;
}

// M^T C^-1 (n x stacked slopes) as a LinearOperator over slopes.
struct WeightedAdjoint {
  using Scalar = double;
  const DataTerm<double>& data;
  [[nodiscard]] Index rows() const { return data.cols(); }
  [[nodiscard]] Index cols() const { return data.model().rows(); }
  void apply(ConstVecView<double> in, VecView<double> out) const noexcept { data.rhs(in, out); }
  void apply_adjoint(ConstVecView<double>, VecView<double>) const noexcept {}
};

Mat<double> dense_normal(const NormalOperator<double>& normal, Prior prior,
                         const LayerBlocks* inv_cov) {
  if (prior == Prior::kLaplacian) return to_dense(normal);
  if (inv_cov == nullptr)
    throw std::invalid_argument("analytic: the exact prior needs Sigma_phi^-1");
  Mat<double> a = to_dense(normal.data());
  for (std::size_t l = 0; l < inv_cov->blocks.size(); ++l) {
    const Mat<double>& b = inv_cov->blocks[l];
    a.block(inv_cov->offsets[l], inv_cov->offsets[l], b.rows(), b.cols()) += b;
  }
  return a;
}

// Eq. 2C-1 for one reconstructor: bt holds the K directions' B^T = H_k^T T side by side.
TomographicError evaluate(const SystemGeometry& gm, Prior prior, const LayerBlocks& cov,
                          const LayerBlocks* inv_cov, const Mat<double>& bt, Index n_nodes) {
  const NormalOperator<double> normal(gm, kOperatorThreads);
  Mat<double> y = bt;
  {
    Mat<double> a = dense_normal(normal, prior, inv_cov);
    Eigen::LLT<Eigen::Ref<Mat<double>>> llt(a);  // in place: no second n x n matrix
    if (llt.info() != Eigen::Success)
      throw std::runtime_error(std::string("analytic: the normal matrix (") + to_string(prior) +
                               ") is not positive definite");
    llt.solveInPlace(y);  // Y = A^-1 H_k^T T^T
  }
  const Index n = y.rows(), cols = y.cols();
  Vec<double> geo(cols), noise(cols);
  // sigma_noise^2: y^T D y, D applied matrix-free.
  Vec<double> q(n);
  for (Index j = 0; j < cols; ++j) {
    normal.data().apply(y.col(j), q);
    noise[j] = y.col(j).dot(q);
  }
  // sigma_geo^2: (R y)^T Sigma (R y).
  Mat<double> w;
  if (prior == Prior::kLaplacian) {
    const Laplacian<double>& lap = normal.regulariser();
    w.resize(n, cols);
    Vec<double> t(n);
    for (Index j = 0; j < cols; ++j) {
      for (int l = 0; l < gm.n_layers(); ++l) {
        const Index off = gm.layer_offset(l);
        const double* yl = y.col(j).data() + off;
        double* wl = w.col(j).data() + off;
        lap.apply_layer(l, yl, t.data() + off);  // L y
        lap.apply_layer(l, t.data() + off, wl);  // L^T L y (L symmetric)
        const double eps = normal.epsilon(l);
        for (Index i = 0; i < gm.grids()[l].size(); ++i) wl[i] += eps * yl[i];
      }
    }
    Mat<double> sw;
    cov.multiply(w, sw);
    for (Index j = 0; j < cols; ++j) geo[j] = w.col(j).dot(sw.col(j));
  } else {
    inv_cov->multiply(y, w);  // Sigma^-1 y; then R Sigma R = Sigma^-1
    for (Index j = 0; j < cols; ++j) geo[j] = w.col(j).dot(y.col(j));
  }
  TomographicError e;
  for (Index k = 0; k * n_nodes < cols; ++k) {
    e.geo_m2.push_back(geo.segment(k * n_nodes, n_nodes).sum() / double(n_nodes));
    e.noise_m2.push_back(noise.segment(k * n_nodes, n_nodes).sum() / double(n_nodes));
  }
  return e;
}

double gib(std::size_t bytes) { return static_cast<double>(bytes) / double(1 << 30); }

}  // namespace

Mat<double> science_operator(const SystemGeometry& g, const Direction& d) {
  const ApertureNodes nodes = aperture_nodes(g);
  return science_operator_transposed(g, nodes, ptt_removal(nodes), d).transpose();
}

SystemGeometry single_step_geometry(const SystemGeometry& g) {
  GeometryConfig c = g.config();
  c.offsets_frames = {0};
  return SystemGeometry(std::move(c), g);  // on g's grids: the same unknowns
}

// ---------------------------------------------------------------------------------------------
// Dense pieces

const char* to_string(Prior p) {
  switch (p) {
    case Prior::kLaplacian: return "laplacian";
    case Prior::kExactPrior: return "exact";
  }
  return "unknown";
}

Mat<double> dense_data_matrix(const SystemGeometry& g) {
  const NormalOperator<double> normal(g, kOperatorThreads);
  return to_dense(normal.data());
}

Mat<double> dense_normal_matrix(const SystemGeometry& g, Prior prior, const LayerBlocks* inv_cov) {
  const NormalOperator<double> normal(g, kOperatorThreads);
  return dense_normal(normal, prior, inv_cov);
}

Mat<double> dense_forward_model(const SystemGeometry& g) {
  const ForwardModel<double> model(g, kOperatorThreads);
  return to_dense(model);
}

Vec<double> noise_variances(const SystemGeometry& g) {
  Vec<double> v(g.n_slopes() * g.n_offsets());
  Index k = 0;
  for (int o = 0; o < g.n_offsets(); ++o)
    for (const Wfs& w : g.wfs())
      for (Index s = 0; s < w.n_slopes(); ++s) v[k++] = w.noise.sigma_rad * w.noise.sigma_rad;
  return v;
}

Mat<double> dense_reconstructor(const SystemGeometry& g, Prior prior, const LayerBlocks* inv_cov) {
  const NormalOperator<double> normal(g, kOperatorThreads);
  const Mat<double> a = dense_normal(normal, prior, inv_cov);
  const Mat<double> mtc = to_dense(WeightedAdjoint{normal.data()});
  Eigen::LLT<Mat<double>> llt(a);
  if (llt.info() != Eigen::Success)
    throw std::runtime_error("analytic: the normal matrix is not positive definite");
  return llt.solve(mtc);
}

// ---------------------------------------------------------------------------------------------
// The evaluation

std::size_t analytic_memory_bytes(const SystemGeometry& g, const AnalyticOptions& o) {
  const std::size_t n = g.n_unknowns();
  std::size_t s2 = 0, max2 = 0;
  for (const Grid& grid : g.grids()) {
    const std::size_t nl = grid.size();
    s2 += nl * nl;
    max2 = std::max(max2, nl * nl);
  }
  const ApertureNodes nodes = aperture_nodes(g);
  const std::size_t columns = std::size_t(nodes.size()) * g.science().size();
  std::size_t words = n * n + s2 + n * std::size_t(nodes.grid.size()) + 4 * n * columns;
  if (o.exact) words += s2 + max2;
  return words * sizeof(double);
}

void check_analytic_memory(const SystemGeometry& g, const AnalyticOptions& o) {
  const std::size_t needed = analytic_memory_bytes(g, o);
  const std::size_t limit =
      o.memory_limit_bytes > 0 ? o.memory_limit_bytes : physical_memory_bytes() / 2;
  if (needed <= limit) return;
  const std::size_t n = g.n_unknowns();
  const ApertureNodes nodes = aperture_nodes(g);
  std::ostringstream s;
  s.precision(3);
  s << "analytic: configuration '" << g.name() << "' is too large for dense matrices: "
    << "n_unknowns = " << n << " (A alone is n^2 doubles = " << gib(n * n * sizeof(double))
    << " GiB), " << g.n_slopes() * g.n_offsets() << " stacked slopes, " << nodes.size()
    << " aperture nodes x " << g.science().size() << " directions; the dense matrices need "
    << gib(needed) << " GiB (" << needed << " bytes), more than the " << gib(limit)
    << " GiB allowed ("
    << (o.memory_limit_bytes > 0 ? "the given limit" : "half the physical memory") << ")";
  throw DenseSizeError(s.str(), needed, limit);
}

AnalyticResult analytic_error(const SystemGeometry& g, const AnalyticOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  check_analytic_memory(g, o);
  if (o.threads > 0) Eigen::setNbThreads(o.threads);
  AnalyticResult r;
  r.memory_bytes = analytic_memory_bytes(g, o);
  r.n_unknowns = g.n_unknowns();
  r.n_slopes_single = g.n_slopes();
  r.n_slopes_multi = g.n_slopes() * g.n_offsets();
  r.directions = g.science();

  const int stages = 2 + (o.laplacian ? 2 : 0) + (o.exact ? 3 : 0);
  int done = 0;
  auto stage = [&] {
    if (o.progress) o.progress(++done, stages);
  };
  const ApertureNodes nodes = aperture_nodes(g);
  r.n_nodes = nodes.size();
  const Mat<double> t = ptt_removal(nodes);
  Mat<double> bt(g.n_unknowns(), r.n_nodes * Index(g.science().size()));
  for (std::size_t k = 0; k < g.science().size(); ++k)
    bt.middleCols(Index(k) * r.n_nodes, r.n_nodes) =
        science_operator_transposed(g, nodes, t, g.science()[k]);

  stage();
  const LayerBlocks cov = layer_covariance(g);
  {
    Mat<double> sb;
    cov.multiply(bt, sb);
    for (std::size_t k = 0; k < g.science().size(); ++k) {
      const Index c0 = Index(k) * r.n_nodes;
      r.uncorrected_m2.push_back(
          bt.middleCols(c0, r.n_nodes).cwiseProduct(sb.middleCols(c0, r.n_nodes)).sum() /
          double(r.n_nodes));
    }
  }
  stage();
  const SystemGeometry single = single_step_geometry(g);
  const bool has_past = g.n_offsets() > 1;
  if (o.laplacian) {
    r.laplacian_single = evaluate(single, Prior::kLaplacian, cov, nullptr, bt, r.n_nodes);
    stage();
    r.laplacian_multi = has_past ? evaluate(g, Prior::kLaplacian, cov, nullptr, bt, r.n_nodes)
                                 : *r.laplacian_single;
    stage();
  }
  if (o.exact) {
    const LayerBlocks inv = inverse(cov);
    stage();
    r.exact_single = evaluate(single, Prior::kExactPrior, cov, &inv, bt, r.n_nodes);
    stage();
    r.exact_multi =
        has_past ? evaluate(g, Prior::kExactPrior, cov, &inv, bt, r.n_nodes) : *r.exact_single;
    stage();
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace tomo
