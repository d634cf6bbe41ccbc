// Analytic tomographic error of a reconstructor with dense matrices (paper Section 2.C,
// Eq. 2C-1 and Appendix A), for configurations small enough to hold n_unknowns^2 doubles.
//
// The truth is the phase x on the reconstruction layers' own grids (as in the paper's analytic
// model: the same 1 m grids for the truth and the estimate), drawn from the von Karman prior
// Sigma_phi (layers independent, block diagonal). The measurements of all time offsets are
// s = M x + n, M the stacked forward model (ForwardModel<double>), which assumes exact frozen
// flow on the grid (s(t - tau) = G H^tau x(t) + n, paper Eq. 2B-2). The reconstructor
//
//   E = A^-1 M^T C_n^-1,   A = M^T C_n^-1 M + R,
//   R = sum_l (L_l^T L_l + eps_l I)   (kLaplacian: the engine's NormalOperator, paper Eq. 2A-4)
//   R = Sigma_phi^-1                  (kExactPrior: the true minimum-mean-square-error estimate)
//
// gives x_hat = E s. In a science direction theta_k (NGS geometry, tau = 0), with H_k the ray
// tracing onto the N aperture nodes inside the pupil annulus and T the removal of piston, tip
// and tilt (least-squares fit on those nodes), Eq. 2C-1 reads
//
//   sigma_geo^2   = (1/N) tr[ T H_k (I - E M) Sigma_phi (I - E M)^T H_k^T T^T ]
//   sigma_noise^2 = (1/N) tr[ T H_k E C_n E^T H_k^T T^T ]
//   sigma_tomo^2  = sigma_geo^2 + sigma_noise^2                       (metres^2 of OPD)
//
// Evaluation without forming E. With D = M^T C_n^-1 M, E M = A^-1 D, so I - E M = A^-1 R, and
// with Y = A^-1 H_k^T T^T (n x N columns, two triangular solves with the Cholesky factor of A):
//
//   sigma_geo^2   = (1/N) tr[ Y^T R Sigma_phi R Y ]   (exact prior: (1/N) tr[ Y^T Sigma_phi^-1 Y ])
//   sigma_noise^2 = (1/N) tr[ Y^T D Y ]               (C_n^-1 C_n C_n^-1 = C_n^-1)
//
// D y and the Laplacian part of R y are applied matrix-free; Sigma_phi and its inverse are
// dense per layer. Dense storage: A (n^2), Sigma_phi blocks (sum n_l^2, and as many again for
// the inverse), a few n x (N K) blocks of columns (K science directions); see
// analytic_memory_bytes.
//
// "single" is the same geometry with only offset 0 (the grids kept, so that the truth and its
// prior are the same for both); "multi" the configured offsets.
#pragma once

#include <cstddef>
#include <functional>
#include <optional>
#include <stdexcept>
#include <vector>

#include "core/geometry.hpp"

namespace tomo {

// ---------------------------------------------------------------------------------------------
// Von Karman covariance (OPD, m^2), r0 at lambda0 = 500 nm, layer of Cn2 fraction f:
//
//   C(r) = (lambda0 / 2 pi)^2 f c (L0 / r0)^(5/3) u^(5/6) K_{5/6}(u),   u = 2 pi r / L0,
//   c = [24/5 Gamma(6/5)]^(5/6) Gamma(11/6) / (2^(5/6) pi^(8/3)) = 0.08583...
//   C(0) = (lambda0 / 2 pi)^2 f c Gamma(5/6) / 2^(1/6) (L0 / r0)^(5/3)
//
// c is fixed by the Kolmogorov limit of the structure function, D(r) = 2 (C(0) - C(r)) =
// 6.88 (r / r0)^(5/3) (lambda0/2pi)^2 f for r << L0 (6.88 = 2 [24/5 Gamma(6/5)]^(5/6)), and
// C is the Fourier transform of the spectrum 0.023 r0^(-5/3) (f^2 + L0^-2)^(-11/6)
// (von_karman_psd; 0.023 is the rounded 0.02289).
// (von_karman_covariance and its constant, core/turbulence.hpp.)

// A symmetric block-diagonal matrix over the stacked layers (one dense block per layer).
struct LayerBlocks {
  std::vector<Mat<double>> blocks;
  std::vector<Index> offsets;  // first row of each block

  [[nodiscard]] Index size() const;
  // out = S in, for any number of columns (out is resized).
  void multiply(const Mat<double>& in, Mat<double>& out) const;
  [[nodiscard]] Mat<double> to_dense() const;
};

// Sigma_phi of the reconstruction layers' grid values: block l holds
// C(|p_i - p_j|; r0, L0, fraction_l) for the nodes p of grid l.
LayerBlocks layer_covariance(const SystemGeometry& g);
// The inverse of every block (Cholesky); throws std::runtime_error if a block is not
// positive definite.
LayerBlocks inverse(const LayerBlocks& s);

// ---------------------------------------------------------------------------------------------
// Science projection. The aperture nodes are g.wfs()[0].nodes(g.oversampling()) (the Fried nodes,
// spaced d / os); only the nodes inside the pupil annulus (r0_in <= |a| <= D/2, with 1e-9 m of
// slack) are kept, each with unit weight: N of them.
struct ApertureNodes {
  Grid grid;                  // all nodes
  std::vector<Index> inside;  // linear indices of the kept nodes
  [[nodiscard]] Index size() const { return Index(inside.size()); }
};
ApertureNodes aperture_nodes(const SystemGeometry& g);

// T = I - Z (Z^T Z)^-1 Z^T on the kept nodes, Z = [1, x, y]: removes piston, tip and tilt
// (an orthogonal projection, N x N).
Mat<double> ptt_removal(const ApertureNodes& nodes);

// B_k = T H_k (N x n): the PTT-removed aperture-plane OPD in direction d, NGS geometry, tau = 0.
Mat<double> science_operator(const SystemGeometry& g, const Direction& d);

// The same geometry with only the time offset 0 and the grids of `g` (the single time-step
// reconstructor on the multi time-step truth).
SystemGeometry single_step_geometry(const SystemGeometry& g);

// ---------------------------------------------------------------------------------------------
// Dense pieces (small cases; the tests compare them with the matrix-free engine).
enum class Prior { kLaplacian, kExactPrior };
const char* to_string(Prior p);

// D = M^T C_n^-1 M (n x n).
Mat<double> dense_data_matrix(const SystemGeometry& g);
// A = D + R; `inv_cov` (Sigma_phi^-1) is required for kExactPrior.
Mat<double> dense_normal_matrix(const SystemGeometry& g, Prior prior,
                                const LayerBlocks* inv_cov = nullptr);
// M (stacked slopes x n) and C_n (its diagonal, rad^2 per slope).
Mat<double> dense_forward_model(const SystemGeometry& g);
Vec<double> noise_variances(const SystemGeometry& g);
// E = A^-1 M^T C_n^-1 (n x stacked slopes).
Mat<double> dense_reconstructor(const SystemGeometry& g, Prior prior,
                                const LayerBlocks* inv_cov = nullptr);

// ---------------------------------------------------------------------------------------------
// The evaluation.
struct AnalyticOptions {
  bool laplacian = true;               // evaluate the L^T L regulariser (the engine's)
  bool exact = true;                   // evaluate the exact prior Sigma_phi^-1
  std::size_t memory_limit_bytes = 0;  // 0: half the physical memory
  int threads = 0;  // threads of the dense algebra (Eigen::setNbThreads; 0: leave as is)
  // Called after each stage (the science operators, the covariance, each reconstructor's
  // evaluation) with (stages done, stages in all), on the calling thread.
  std::function<void(int done, int total)> progress;
};

// The error variances of one reconstructor, one value per science direction, m^2.
struct TomographicError {
  std::vector<double> geo_m2, noise_m2;
  [[nodiscard]] double tomo_m2(std::size_t k) const { return geo_m2[k] + noise_m2[k]; }
};

struct AnalyticResult {
  Index n_unknowns = 0;
  Index n_slopes_single = 0, n_slopes_multi = 0;
  Index n_nodes = 0;  // N, aperture nodes per direction
  std::vector<Direction> directions;
  std::vector<double> uncorrected_m2;  // (1/N) tr[T H_k Sigma_phi H_k^T T^T]
  std::optional<TomographicError> laplacian_single, laplacian_multi;
  std::optional<TomographicError> exact_single, exact_multi;
  std::size_t memory_bytes = 0;  // the estimate the check used
  double seconds = 0.0;
};

// A configuration whose dense matrices do not fit. The message names the sizes.
class DenseSizeError : public std::length_error {
 public:
  DenseSizeError(const std::string& what, std::size_t needed, std::size_t available)
      : std::length_error(what), needed_(needed), available_(available) {}
  [[nodiscard]] std::size_t needed_bytes() const { return needed_; }
  [[nodiscard]] std::size_t available_bytes() const { return available_; }

 private:
  std::size_t needed_, available_;
};

// Peak bytes of the dense matrices analytic_error allocates:
//   8 [ n^2 (A) + sum_l n_l^2 (Sigma_phi) + sum_l n_l^2 (Sigma_phi^-1, exact prior only)
//       + max_l n_l^2 (inversion workspace, exact only) + n * nodes (H_k^T, all nodes)
//       + 4 n N K (T H_k^T columns, Y, R Y, Sigma R Y) ].
std::size_t analytic_memory_bytes(const SystemGeometry& g, const AnalyticOptions& o = {});
// Throws DenseSizeError when analytic_memory_bytes exceeds the limit.
void check_analytic_memory(const SystemGeometry& g, const AnalyticOptions& o = {});

AnalyticResult analytic_error(const SystemGeometry& g, const AnalyticOptions& o = {});

}  // namespace tomo
