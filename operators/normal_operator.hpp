// The stacked normal operator of the multi time-step MAP estimate (DESIGN.md section 1,
// paper Eqs. 6 and 8):
//
//   A = sum_tau sum_w (G_w H_w^tau)^T C_w^-1 (G_w H_w^tau) + sum_l (L_l^T L_l + eps_l I)
//   b = sum_tau sum_w (G_w H_w^tau)^T C_w^-1 s_w(t - tau)
//
// with eps_l = epsilon * alpha_l^2 (alpha_l the Laplacian scale of layer l). The single
// time-step system is the case offsets = {0}. The data term is DataTerm (data_term.hpp), with
// the weights C^-1 of a FrameWeights. One application is one fused pass: beams in
// parallel (H, G, C^-1, G^T into a node buffer per beam), then layers in parallel
// (L^T L + eps, and H^T gathered from every beam), so A x never holds an intermediate slope
// vector of the whole system and never depends on the thread count.
#pragma once

#include <memory>
#include <vector>

#include "operators/data_term.hpp"
#include "operators/laplacian.hpp"

namespace tomo {

template <class T>
class NormalOperator {
 public:
  using Scalar = T;
  // With the weights of a driver (`weights` must outlive the operator; it reads them at every
  // apply, so a driver that masks them for a frame changes A and b for that frame).
  NormalOperator(const SystemGeometry& g, const FrameWeights<T>& weights, int threads = 0);
  // With weights of its own: every beam active, the WFS's 1/sigma^2 (studies, tests).
  explicit NormalOperator(const SystemGeometry& g, int threads = 0);

  [[nodiscard]] Index rows() const { return data_.cols(); }
  [[nodiscard]] Index cols() const { return data_.cols(); }

  void apply(ConstVecView<T> x, VecView<T> out) const noexcept;
  void apply_adjoint(ConstVecView<T> x, VecView<T> out) const noexcept { apply(x, out); }
  // b = M^T C^-1 s for the stacked slopes s (ForwardModel's layout).
  void rhs(ConstVecView<T> slopes, VecView<T> b) const noexcept { data_.rhs(slopes, b); }
  // The same with beam k's slopes at beam_slopes[k] (DataTerm::rhs).
  void rhs(const T* const* beam_slopes, VecView<T> b) const noexcept { data_.rhs(beam_slopes, b); }

  [[nodiscard]] const DataTerm<T>& data() const { return data_; }
  [[nodiscard]] const ForwardModel<T>& model() const { return data_.model(); }
  [[nodiscard]] const FrameWeights<T>& weights() const { return data_.weights(); }
  [[nodiscard]] const Laplacian<T>& regulariser() const { return reg_; }
  [[nodiscard]] T epsilon(int l) const { return eps_[l]; }

 private:
  std::unique_ptr<FrameWeights<T>> own_weights_;  // the second constructor's
  DataTerm<T> data_;
  Laplacian<T> reg_;
  std::vector<T> eps_;
  // Scratch of apply (L x, one layer at a time), so one operator is not applied from two
  // threads at once.
  std::unique_ptr<Vec<T>> tmp_;
};

}  // namespace tomo
