// Laplacian regulariser L = blockdiag(L_1 .. L_L) over the stacked layers.
//
// L_l = alpha_l * D, with D the 5-point graph Laplacian on layer l's grid:
//   (D x)_i = sum over the existing neighbours j of i of (x_j - x_i)
// (a node on an edge has fewer neighbours; nothing outside the grid is assumed). D is
// symmetric, D 1 = 0, so piston is unregularised; the term eps_l I (NormalOperator) keeps A
// positive definite.
//
// The scale alpha_l makes alpha_l^2 D^T D approximate the inverse covariance of the layer's
// grid values (Ellerbroek 2002). Derivation (docs/physics.md, "Regulariser"): the optical-path
// PSD of layer l is Phi_l(f) = c_l (f^2 + L0^-2)^(-11/6) with
//   c_l = 0.023 r0^(-5/3) (lambda0 / 2 pi)^2 frac_l,  lambda0 = 500 nm, f in cycles/m,
// the DTFT symbol of the sampled covariance is Phi_l(f)/dx^2, so the inverse covariance has
// the symbol dx^2 / Phi_l(f). The symbol of D^T D is (4 sin^2(pi fx dx) + 4 sin^2(pi fy dx))^2.
// alpha_l^2 matches the two exactly at f_ref = 1/(8 dx) along x (Kolmogorov part, f_ref being
// well above 1/L0); elsewhere they differ as f^(4 - 11/3) = f^(1/3) and by the stencil's sine.
#pragma once

#include <vector>

#include "core/geometry.hpp"
#include "core/turbulence.hpp"  // von_karman_psd, the spectrum alpha is matched to

namespace tomo {

// The reference frequency (cycles/m) where alpha matches the inverse spectrum.
inline double laplacian_reference_frequency(double dx) { return 1.0 / (8.0 * dx); }
// alpha_l for a layer of Cn2 fraction `fraction` on a grid of spacing dx.
double laplacian_scale(double r0_500nm, double fraction, double dx);

template <class T>
class Laplacian {
 public:
  using Scalar = T;
  Laplacian(const SystemGeometry& g);

  [[nodiscard]] Index rows() const { return n_; }
  [[nodiscard]] Index cols() const { return n_; }
  [[nodiscard]] double alpha(int l) const { return alpha_[l]; }

  void apply(ConstVecView<T> x, VecView<T> out) const noexcept;
  void apply_adjoint(ConstVecView<T> x, VecView<T> out) const noexcept { apply(x, out); }
  // Layer l alone: out_l = L_l x_l (raw pointers at the layer's first value).
  void apply_layer(int l, const T* x, T* out) const noexcept;

 private:
  std::vector<Grid> grids_;
  std::vector<Index> offset_;
  std::vector<double> alpha_;
  Index n_ = 0;
};

}  // namespace tomo
