// Jacobi preconditioner M^-1 = diag(A)^-1.
//
// The diagonal of the matrix-free A is found by probing: unknowns are coloured by
// (layer, i mod P, j mod P) with P = ceil(os r) + 3, r the largest step between a slope's
// aperture nodes on that layer, in cells (1 on plain grids, up to 1/(1 - h/H) for an NGS on
// cone-coordinate grids). A slope touches, on each layer, nodes within a patch of at most
// os r + 2 cells (its os + 1 aperture nodes, each with a 2x2 bilinear stencil), and L^T L
// couples nodes within 2 cells; so two
// unknowns of one colour are never coupled by A, and (A e_c)_j = A_jj for every j of colour c.
// That costs L P^2 applications of A at set-up (the constructor), nothing per apply.
#pragma once

#include "core/types.hpp"
#include "operators/normal_operator.hpp"

namespace tomo {

template <class T>
class JacobiPreconditioner {
 public:
  using Scalar = T;
  // The diagonal of `a`, probed (probe_diagonal). Allocates; set-up only.
  JacobiPreconditioner(const SystemGeometry& g, const NormalOperator<T>& a);

  [[nodiscard]] Index rows() const { return inv_diag_.size(); }
  [[nodiscard]] Index cols() const { return inv_diag_.size(); }
  [[nodiscard]] const Vec<T>& diagonal() const { return diag_; }
  void apply(ConstVecView<T> r, VecView<T> z) const noexcept { z = inv_diag_.cwiseProduct(r); }
  void apply_adjoint(ConstVecView<T> r, VecView<T> z) const noexcept { apply(r, z); }

 private:
  Vec<T> diag_, inv_diag_;
};

// The diagonal of A by probing (see above).
template <class T>
Vec<T> probe_diagonal(const SystemGeometry& g, const NormalOperator<T>& a);

}  // namespace tomo
