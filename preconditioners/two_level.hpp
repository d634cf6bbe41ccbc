// A two-level preconditioner: FDPCG (fourier.hpp) plus an exact coarse-space correction that
// sees the footprints.
//
//   M^-1 r = F^-1 r + Z E^-1 Z^T r,   E = Z^T A Z
//
// F^-1 is the Fourier preconditioner, whose blocks take every beam to see the whole periodic
// grid. Z holds bilinear hat functions on a coarse grid of every s-th node of each layer
// (s = `coarse_spacing`, or a spacing per layer; nodes 0, s, 2s, ... up to the first at or
// past the layer's last node), and E is the Galerkin coarse operator formed from the matrix-free A itself (one
// application of A per coarse node at set-up), so for the smooth errors it spans it holds
// exactly what the finite footprints, the unseen regions and the wrap-around make of A: the
// part of the spectrum F^-1 gets wrong (docs/solver.md, "A preconditioner that knows the
// footprints"). An additive two-level method (a Schwarz method with one global coarse space):
// both terms are symmetric, F^-1 is positive definite and Z E^-1 Z^T positive semidefinite,
// so M^-1 is symmetric positive definite.
//
// E is sparse (a hat couples, through every beam, with the hats its rays reach on the other
// layers), and is factored once by a sparse Cholesky decomposition (Eigen's SimplicialLLT, AMD
// ordering) in double, from A in double whatever the working precision. Set-up (the constructor) allocates and may throw; it costs one A per
// coarse node, which makes it slower than FD's (seconds on the ELT cases: an RTC builds it
// beside the loop). apply allocates nothing; every value it computes is a fixed sum in a fixed
// order (the restriction per coarse node, the prolongation per fine node, the triangular solves
// in one thread), so the result does not depend on the thread count.
#pragma once

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <memory>
#include <vector>

#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"

namespace tomo {

// The coarse spacing's bounds, in fine nodes.
inline constexpr int kMinCoarseSpacing = 2;
inline constexpr int kMaxCoarseSpacing = 1024;

template <class T>
class TwoLevelPreconditioner {
 public:
  using Scalar = T;
  // `a`: the operator whose Galerkin coarse operator is formed, read at set-up only (for
  // float, E is formed from a double operator with the geometry's weights instead).
  // `layer_spacings`: one spacing per layer (in the geometry's layer order), which then
  // replace `coarse_spacing`; empty: `coarse_spacing` on every layer.
  TwoLevelPreconditioner(const SystemGeometry& g, const NormalOperator<T>& a, int coarse_spacing,
                         FourierOptions fourier = {}, const std::vector<int>& layer_spacings = {});
  TwoLevelPreconditioner(const TwoLevelPreconditioner&) = delete;
  TwoLevelPreconditioner& operator=(const TwoLevelPreconditioner&) = delete;

  [[nodiscard]] Index rows() const { return n_; }
  [[nodiscard]] Index cols() const { return n_; }
  [[nodiscard]] Index coarse_size() const { return coarse_n_; }
  [[nodiscard]] int spacing(int layer) const { return layers_[std::size_t(layer)].s; }
  // Nonzeros of the coarse operator E and of its Cholesky factor.
  [[nodiscard]] Index coarse_nonzeros() const { return coarse_nonzeros_; }
  [[nodiscard]] Index factor_nonzeros() const {
    return factor_.matrixL().nestedExpression().nonZeros();
  }

  void apply(ConstVecView<T> r, VecView<T> z) const noexcept;
  void apply_adjoint(ConstVecView<T> r, VecView<T> z) const noexcept { apply(r, z); }

 private:
  struct CoarseLayer {
    Index fine_offset = 0, coarse_offset = 0;
    int s = 0;  // the layer's coarse spacing
    int nx = 0, ny = 0, cnx = 0, cny = 0;
  };
  // y = Z^T x and x += Z y on contiguous vectors of the fine (U) and coarse (double) sizes.
  template <class U>
  void restrict_values(const U* x, double* y) const noexcept;
  template <class U>
  void prolong(const double* y, U* x) const noexcept;

  Index n_ = 0;
  int threads_ = 1;
  int spacing_ = 0;
  std::unique_ptr<FourierPreconditioner<T>> fd_;
  std::vector<CoarseLayer> layers_;
  Index coarse_n_ = 0;
  Index coarse_nonzeros_ = 0;
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> factor_;
  mutable Vec<double> coarse_rhs_, permuted_;  // apply's scratch
};

}  // namespace tomo
