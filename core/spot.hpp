// The Shack-Hartmann spot of one subaperture and the noise of its centre of gravity
// (docs/physics.md, "Elongated LGS spots").
//
// A sodium LGS is a column of light: the launch telescope at pupil position L sends the beam
// up through the sodium layer (density Na(h), the paper's truncated Gaussian: exp(-(h - h_Na)^2
// / (2 s^2)) for |h - h_Na| < s, 0 beyond), and a subaperture at pupil position p sees the
// column's point at height h at the angle (L - p) / h from the LGS direction. So its spot is
// the intrinsic spot (a Gaussian of the configured FWHM) smeared along the direction of L - p
// by the sodium profile, over an angle |L - p| (1/h_min - 1/h_max); its rms along that
// direction grows linearly with the distance to the launch, |L - p| rms_h / h_Na^2, and a
// subaperture next to the launch sees a round spot.
//
// The spot is imaged on a window of n x n pixels of scale `pixel_rad`, centred on the spot's
// centre of gravity (the centroider tracks it), and its centre of gravity is computed from
// the counts n_p = Poisson(I_p) + read noise N(0, ron^2). To first order in the noise,
//
//   c = sum_p r_p n_p / sum_p n_p,   C = sum_p (r_p - c)(r_p - c)^T (I_p + ron^2) / N_w^2,
//
// r_p the pixel centres, I_p the expected counts (the spot's integral over pixel p times the
// photo-electrons per subaperture), N_w their sum over the window: the covariance includes
// the pixelisation, the window's truncation of a long spot and the correlation of the x and y
// noise of a spot elongated along neither axis. For a window that holds the whole spot and
// pixels much smaller than it, it tends to the closed form
//
//   C = (S + p^2/12 I) / N + ron^2 p^2 n^2 (n^2 - 1) / (12 N^2) I,
//
// S the covariance of the spot's light (sigma_s^2 I plus the elongation's rms squared along
// L - p). The first-order form assumes the window holds most of the spot; the configuration
// refuses one that holds less than kMinWindowLight of any subaperture's spot.
#pragma once

#include <array>
#include <vector>

#include "core/geometry.hpp"

namespace tomo {

// The least fraction of a subaperture's spot light the centroiding window must hold.
inline constexpr double kMinWindowLight = 0.5;
// The most spot pixels (subapertures^2 x window^2) a WFS with elongated spots may have: each
// subaperture's spot is imaged, at up to 257 sub-spots per pixel (about a second at the bound;
// the ELT presets have 1.3e5).
inline constexpr double kMaxSpotPixels = 4e6;

// The expected image of one subaperture's spot on its window: window_pixels^2 counts (x
// fastest, row 0 at the lowest y), pixel (i, j) centred at ((i - (n-1)/2) p, (j - (n-1)/2) p)
// from the window centre, and the window centred on the spot's centre of gravity.
struct SpotImage {
  int n = 0;                   // pixels per side
  double pixel_rad = 0.0;      // pixel scale
  std::vector<double> counts;  // expected photo-electrons per pixel
  double read_noise_e = 0.0;   // rms read noise per pixel
  double photons = 0.0;        // photo-electrons of the whole spot (counts hold <= this)
  [[nodiscard]] double x(int i) const { return (i - 0.5 * (n - 1)) * pixel_rad; }
  [[nodiscard]] double y(int j) const { return (j - 0.5 * (n - 1)) * pixel_rad; }
  // The expected counts in the window (photons, less what the window clips).
  [[nodiscard]] double held() const;
  // The centre of gravity of the expected counts, radians from the window centre.
  [[nodiscard]] std::array<double, 2> centre() const;
};

// The spot of the subaperture centred at pupil position (px, py) m under the detector model
// `noise` (noise.photons > 0); elongated when noise.elongation is on.
SpotImage spot_image(const SlopeNoise& noise, double px, double py);

// The rms elongation of that spot, radians along the direction of L - p (0 for a round
// spot), and that direction's angle from +x.
double spot_elongation_rad(const SlopeNoise& noise, double px, double py);
double spot_elongation_angle(const SlopeNoise& noise, double px, double py);

// The first-order covariance of the centre of gravity of `image` (formula above), rad^2.
SlopeCovariance centroid_covariance(const SpotImage& image);

// The per-subaperture covariances of WFS w (n_valid entries, valid-subaperture order) under
// its detector model with elongation. Throws std::invalid_argument naming the window when it
// holds less than kMinWindowLight of a subaperture's spot.
std::vector<SlopeCovariance> elongated_covariances(const Wfs& w);

}  // namespace tomo
