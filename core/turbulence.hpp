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

}  // namespace tomo
