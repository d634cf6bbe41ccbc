// Noise weighting C_w^-1 of one WFS: a symmetric 2x2 block per valid subaperture acting on
// its (sx, sy) pair. With isotropic noise the block is diag(1/sigma^2, 1/sigma^2); elongated
// LGS spots give full blocks (radial and azimuthal variances rotated to x, y). A block of
// zeros removes a subaperture (flagged or dead) from the fit.
#pragma once

#include <vector>

#include "core/geometry.hpp"

namespace tomo {

template <class T>
class NoiseWeight {
 public:
  using Scalar = T;
  // The inverse of the WFS's noise covariance: 1/sigma^2 on both axes, or with elongated
  // spots the inverse of each subaperture's 2x2 block (core/spot.hpp).
  explicit NoiseWeight(const Wfs& wfs);

  [[nodiscard]] Index rows() const { return 2 * n_valid(); }
  [[nodiscard]] Index cols() const { return rows(); }
  [[nodiscard]] Index n_valid() const { return Index(xx_.size()); }

  // Sets the inverse-covariance block of subaperture s (index among the valid ones).
  void set_block(Index s, T xx, T xy, T yy) noexcept {
    xx_[s] = xx;
    xy_[s] = xy;
    yy_[s] = yy;
  }
  // Elongated spot: variances along and across the direction `angle_rad` from +x.
  void set_elongated(Index s, double sigma_radial, double sigma_azimuthal, double angle_rad);

  // This weight = `base` with the blocks of subapertures whose `keep` flag is 0 zeroed.
  // Returns whether any block changed.
  bool assign_masked(const NoiseWeight& base, const unsigned char* keep) noexcept {
    bool changed = false;
    for (Index s = 0; s < n_valid(); ++s) {
      const T k = keep[s] ? T(1) : T(0);
      const T xx = k * base.xx_[s], xy = k * base.xy_[s], yy = k * base.yy_[s];
      changed |= xx != xx_[s] || xy != xy_[s] || yy != yy_[s];
      xx_[s] = xx;
      xy_[s] = xy;
      yy_[s] = yy;
    }
    return changed;
  }

  void apply(ConstVecView<T> in, VecView<T> out) const noexcept { apply(in.data(), out.data()); }
  void apply_adjoint(ConstVecView<T> in, VecView<T> out) const noexcept { apply(in, out); }
  void apply(const T* in, T* out) const noexcept;  // may be in place

 private:
  std::vector<T> xx_, xy_, yy_;
};

}  // namespace tomo
