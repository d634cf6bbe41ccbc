#include "operators/noise_weight.hpp"

#include <cmath>

namespace tomo {

template <class T>
NoiseWeight<T>::NoiseWeight(const Wfs& wfs) {
  const T w = static_cast<T>(1.0 / (wfs.noise.sigma_rad * wfs.noise.sigma_rad));
  xx_.assign(wfs.n_valid(), w);
  xy_.assign(wfs.n_valid(), T(0));
  yy_.assign(wfs.n_valid(), w);
  if (!wfs.elongated()) return;
  for (Index s = 0; s < wfs.n_valid(); ++s) {
    const SlopeCovariance c = wfs.covariance(int(s));
    const double inv_det = 1.0 / (c.xx * c.yy - c.xy * c.xy);
    set_block(s, static_cast<T>(c.yy * inv_det), static_cast<T>(-c.xy * inv_det),
              static_cast<T>(c.xx * inv_det));
  }
}

template <class T>
void NoiseWeight<T>::set_elongated(Index s, double sigma_radial, double sigma_azimuthal,
                                   double angle_rad) {
  // C = R diag(sr^2, sa^2) R^T, so C^-1 = R diag(1/sr^2, 1/sa^2) R^T.
  const double c = std::cos(angle_rad), sn = std::sin(angle_rad);
  const double a = 1.0 / (sigma_radial * sigma_radial);
  const double b = 1.0 / (sigma_azimuthal * sigma_azimuthal);
  set_block(s, static_cast<T>(a * c * c + b * sn * sn), static_cast<T>((a - b) * c * sn),
            static_cast<T>(a * sn * sn + b * c * c));
}

template <class T>
void NoiseWeight<T>::apply(const T* in, T* out) const noexcept {
  const Index nv = n_valid();
  for (Index s = 0; s < nv; ++s) {
    const T sx = in[s], sy = in[nv + s];
    out[s] = xx_[s] * sx + xy_[s] * sy;
    out[nv + s] = xy_[s] * sx + yy_[s] * sy;
  }
}

template class NoiseWeight<float>;
template class NoiseWeight<double>;

}  // namespace tomo
