// Turbulence statistics shared by the model and the simulation: the von Karman spectrum of the
// optical path difference of one layer.
//
//   Phi(f) = 0.023 r0^(-5/3) (lambda0 / 2 pi)^2 fraction (f^2 + L0^-2)^(-11/6)
//
// metres^2 per (cycles/m)^2, f in cycles per metre, r0 the Fried parameter of the whole
// atmosphere at lambda0 = 500 nm, `fraction` the layer's part of the Cn2 integral. The factor
// (lambda0 / 2 pi)^2 turns radians of phase at 500 nm into metres of OPD. The regulariser
// (operators/laplacian.hpp) is scaled from it, the phase screens (sim/phase_screen.hpp) are
// drawn from it.
#pragma once

namespace tomo {

// The spectrum's amplitude 0.023 r0^(-5/3) (lambda0 / 2 pi)^2 fraction, m^2 (cycles/m)^(11/3).
double turbulence_psd_amplitude(double r0_500nm, double fraction);
// Phi(f) above.
double von_karman_psd(double f, double r0_500nm, double outer_scale, double fraction);
// Its Kolmogorov limit (infinite outer scale): amplitude * f^(-11/3).
double kolmogorov_psd(double f, double r0_500nm, double fraction);

// Variance of the OPD of a von Karman layer (piston included, infinite aperture), m^2:
//   0.0863 (L0 / r0)^(5/3) (lambda0 / 2 pi)^2 fraction
// (the integral of Phi over the plane). The bound of a plausible reconstruction.
double von_karman_opd_variance(double r0_500nm, double outer_scale, double fraction);
// One-axis variance of the gradient tilt (G-tilt: the average slope, radians of angle of
// arrival) of Kolmogorov turbulence over a square aperture of side d (Tyler 1994):
//   0.170 (lambda0 / d)^2 (d / r0)^(5/3) fraction = 0.170 lambda0^2 d^(-1/3) r0^(-5/3) fraction
// An outer scale only lowers it: the upper estimate of a subaperture's turbulent slope.
double gtilt_variance(double d, double r0_500nm, double fraction);

// The covariance function of the OPD of a von Karman layer, m^2 (the Fourier transform of
// Phi; Conan 2008):
//   B(r) = c (L0 / r0)^(5/3) (lambda0 / 2 pi)^2 fraction (2 pi r / L0)^(5/6) K_{5/6}(2 pi r / L0),
//   c = (24/5 Gamma(6/5))^(5/6) Gamma(11/6) / (2^(5/6) pi^(8/3)) = 0.08583,
// so that the structure function 2 (B(0) - B(r)) tends to 6.88 (r / r0)^(5/3) (radians^2 at
// 500 nm) for r << L0, and B(0) is von_karman_opd_variance.
double von_karman_covariance_constant();
double von_karman_covariance(double r, double r0_500nm, double outer_scale, double fraction);

}  // namespace tomo
