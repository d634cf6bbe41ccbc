// Shack-Hartmann gradient G_w in the Fried geometry (DESIGN.md section 1).
//
// The aperture plane is sampled at os nodes per subaperture side ((n os + 1)^2 nodes). For a
// valid subaperture with lower-left node (I, J) the slopes are the gradient averaged over the
// subaperture, i.e. the edge differences weighted by the trapezoidal rule along the edge:
//
//   sx = (1/d) sum_k t_k [phi(I+os, J+k) - phi(I, J+k)],
//   sy = (1/d) sum_k t_k [phi(I+k, J+os) - phi(I+k, J)],   t = (1/2, 1, ..., 1, 1/2) / os
//
// which for os = 1 is exactly the Fried formula sx = (p10 + p11 - p00 - p01) / (2d).
// A WFS with a pupil amplitude map weights the os x os cells of each subaperture instead
// (gradient_cell_weights in core/geometry.hpp: the amplitude-weighted mean of the cells'
// Fried gradients), which is the rule above for a uniform amplitude and the Fried formula
// whatever the amplitude at os = 1.
// Slopes are dimensionless (radians of angle of arrival); the output of one WFS is all x
// slopes of its valid subapertures, then all y slopes.
// Without an amplitude map the valid subapertures are taken in runs of consecutive ones along
// x (consecutive slopes, nodes os apart). At os = 1 both G and G^T are stencils over contiguous
// memory that the compiler vectorises; G^T is then, per node of a run's two node rows, the
// difference of the two neighbouring subapertures' weights (no scatter). At os > 1 G^T is the
// same gather over the run's os + 1 node rows (each node written once per pass); G keeps the
// per-subaperture edge sums, which only read.
#pragma once

#include <vector>

#include "core/geometry.hpp"

namespace tomo {

template <class T>
class ShGradient {
 public:
  using Scalar = T;
  ShGradient(const Wfs& wfs, int oversampling);

  [[nodiscard]] Index rows() const { return 2 * Index(corner_.size()); }
  [[nodiscard]] Index cols() const { return Index(side_) * side_; }

  void apply(ConstVecView<T> phase, VecView<T> slopes) const noexcept;
  void apply_adjoint(ConstVecView<T> slopes, VecView<T> phase) const noexcept;
  // Raw-pointer forms used by the fused drivers: slopes = G phase; phase += G^T slopes.
  void apply(const T* phase, T* slopes) const noexcept;
  void add_adjoint(const T* slopes, T* phase) const noexcept;

 private:
  void add_adjoint_runs(const T* slopes, T* phase) const noexcept;  // os > 1, no amplitude map

  int os_ = 1;
  int side_ = 0;               // nodes per side
  T inv_pitch_ = 1;            // 1/d
  std::vector<T> edge_;        // trapezoidal weights t_k, k = 0..os
  std::vector<Index> corner_;  // node index of each valid subaperture's lower-left corner
  std::vector<T> cell_;        // amplitude weights a_c / (2h), os^2 per subaperture; empty: edge_
  struct Run {
    Index corner;  // the first subaperture's lower-left node
    Index first;   // its index among the valid subapertures
    Index length;  // subapertures in the run
  };
  std::vector<Run> runs_;  // without amplitude weights: runs of consecutive subapertures
};

}  // namespace tomo
