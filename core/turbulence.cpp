#include "core/turbulence.hpp"

#include <cmath>

#include "core/types.hpp"

namespace tomo {

double turbulence_psd_amplitude(double r0_500nm, double fraction) {
  const double k = kR0Wavelength / (2.0 * kPi);  // radians of phase at 500 nm -> metres of OPD
  return 0.023 * std::pow(r0_500nm, -5.0 / 3.0) * k * k * fraction;
}

double von_karman_psd(double f, double r0_500nm, double outer_scale, double fraction) {
  return turbulence_psd_amplitude(r0_500nm, fraction) *
         std::pow(f * f + 1.0 / (outer_scale * outer_scale), -11.0 / 6.0);
}

double kolmogorov_psd(double f, double r0_500nm, double fraction) {
  return turbulence_psd_amplitude(r0_500nm, fraction) * std::pow(f, -11.0 / 3.0);
}

double von_karman_opd_variance(double r0_500nm, double outer_scale, double fraction) {
  const double k = kR0Wavelength / (2.0 * kPi);
  return 0.0863 * std::pow(outer_scale / r0_500nm, 5.0 / 3.0) * k * k * fraction;
}

double gtilt_variance(double d, double r0_500nm, double fraction) {
  return 0.170 * kR0Wavelength * kR0Wavelength * std::pow(d, -1.0 / 3.0) *
         std::pow(r0_500nm, -5.0 / 3.0) * fraction;
}

double von_karman_covariance_constant() {
  return std::pow(24.0 / 5.0 * std::tgamma(6.0 / 5.0), 5.0 / 6.0) * std::tgamma(11.0 / 6.0) /
         (std::pow(2.0, 5.0 / 6.0) * std::pow(kPi, 8.0 / 3.0));
}

double von_karman_covariance(double r, double r0_500nm, double outer_scale, double fraction) {
  const double k = kR0Wavelength / (2.0 * kPi);  // radians of phase at 500 nm -> metres of OPD
  const double scale = k * k * fraction * von_karman_covariance_constant() *
                       std::pow(outer_scale / r0_500nm, 5.0 / 3.0);
  const double u = 2.0 * kPi * r / outer_scale;
  // u^nu K_nu(u) -> 2^(nu - 1) Gamma(nu) as u -> 0 (nu = 5/6); the series is accurate to
  // rounding below u = 1e-10.
  if (u < 1e-10) return scale * std::tgamma(5.0 / 6.0) / std::pow(2.0, 1.0 / 6.0);
  return scale * std::pow(u, 5.0 / 6.0) * std::cyl_bessel_k(5.0 / 6.0, u);
}

}  // namespace tomo
