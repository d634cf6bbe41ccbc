// The stacked normal operator of the multi time-step MAP estimate (DESIGN.md section 1,
// paper Eqs. 6 and 8):
//
//   A = sum_tau sum_w (G_w H_w^tau)^T C_w^-1 (G_w H_w^tau) + sum_l (L_l^T L_l + eps_l I)
//   b = sum_tau sum_w (G_w H_w^tau)^T C_w^-1 s_w(t - tau)
//
// with eps_l = epsilon * alpha_l^2 (alpha_l the Laplacian scale of layer l). The single
// time-step system is the case offsets = {0}. One application is one fused pass: beams in
// parallel (H, G, C^-1, G^T into a node buffer per beam), then layers in parallel
// (L^T L + eps, and H^T gathered from every beam), so A x never holds an intermediate slope
// vector of the whole system and never depends on the thread count.
#pragma once

#include <vector>

#include "operators/forward_model.hpp"
#include "operators/laplacian.hpp"

namespace tomo {

template <class T>
class NormalOperator {
 public:
  using Scalar = T;
  explicit NormalOperator(const SystemGeometry& g, int threads = 0);

  [[nodiscard]] Index rows() const { return model_.cols(); }
  [[nodiscard]] Index cols() const { return model_.cols(); }

  void apply(ConstVecView<T> x, VecView<T> out) const noexcept;
  void apply_adjoint(ConstVecView<T> x, VecView<T> out) const noexcept { apply(x, out); }
  // b = M^T C^-1 s for the stacked slopes s (ForwardModel's layout).
  void rhs(ConstVecView<T> slopes, VecView<T> b) const noexcept {
    model_.weighted_adjoint(slopes, b);
  }

  [[nodiscard]] ForwardModel<T>& model() { return model_; }
  [[nodiscard]] const ForwardModel<T>& model() const { return model_; }
  [[nodiscard]] const Laplacian<T>& regulariser() const { return reg_; }
  [[nodiscard]] T epsilon(int l) const { return eps_[l]; }

 private:
  ForwardModel<T> model_;
  Laplacian<T> reg_;
  std::vector<T> eps_;
  mutable Vec<T> tmp_;  // L x, one layer at a time
};

}  // namespace tomo
