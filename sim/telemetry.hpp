// Geometric Shack-Hartmann telemetry from a frozen-flow or boiling atmosphere (simulation
// truth; a boiling one must be advanced to cover each frame's time, sim/atmosphere.hpp).
//
// WFS w samples the aperture-plane OPD towards its guide star on the grid w.nodes(os) of
// os = sim_oversampling intervals per subaperture side ((n os + 1)^2 nodes, centred on the
// pupil): phi(a) = atmosphere.path(star, a, t). The slopes of a valid subaperture with
// lower-left node (I, J) are its average gradient by the trapezoidal edge rule of
// operators/sh_gradient.hpp,
//
//   sx = (1/d) sum_k t_k [phi(I+os, J+k) - phi(I, J+k)],
//   sy = (1/d) sum_k t_k [phi(I+k, J+os) - phi(I+k, J)],   t = (1/2, 1, ..., 1, 1/2) / os,
//
// (with a pupil amplitude map, the amplitude-weighted mean of the os x os cells' Fried
// gradients, gradient_cell_weights in core/geometry.hpp), dimensionless (radians of angle
// of arrival), plus, when noise is on, the WFS's slope noise. Layout: WFS after WFS, each all
// x slopes of its valid subapertures (row-major order) then all y slopes (g.n_slopes() per
// frame).
//
// The noise is drawn one of two ways (NoiseDraw):
//  - kGaussian: white Gaussian noise of rms w.noise.sigma_rad per slope, or, for a WFS with
//    elongated spots, correlated (x, y) pairs of each subaperture's 2x2 covariance
//    (w.covariance(s), core/spot.hpp; drawn as L z, L its Cholesky factor);
//  - kPixels: the centroider itself. Each subaperture's expected spot image (spot_image in
//    core/spot.hpp, from the WFS's detector model) is drawn with Poisson photon noise and
//    Gaussian read noise per pixel, its centre of gravity is taken in the window, and the
//    noise is that centre minus the noise-free image's. It is added to the geometric slope
//    (the spot's motion is not imaged, so the centroider's gain is 1). Needs a detector
//    model (noise.photons) on every WFS. It checks the first-order covariance of core/spot.hpp
//    against the centroider it models (tests/sim/telemetry_test.cpp).
//
// Noise is deterministic: frame(t) draws it from generators seeded with
// mix_seed(noise_seed, bits of t), in slope order (kGaussian; per subaperture x then y for an
// elongated WFS) or subaperture order (kPixels), after the geometric part; the same
// (noise_seed, t) gives the same slopes whatever the thread count. The geometric part runs
// in one OpenMP loop over the node rows of all WFS, and only when a frame has enough work
// (small frames stay serial: a parallel region per tiny frame costs more than it saves,
// and much more on a loaded machine).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/spot.hpp"
#include "sim/atmosphere.hpp"

namespace tomo::sim {

inline constexpr int kDefaultSimOversampling = 4;
// The bound of sim_oversampling, the phase samples per subaperture side (beyond it the cells of
// a 60x60 WFS no longer fit an int).
inline constexpr int kMaxSimOversampling = 64;

enum class NoiseDraw { kGaussian, kPixels };
// "gaussian" or "pixels"; parse_noise_draw throws std::invalid_argument naming the value.
const char* to_string(NoiseDraw d);
NoiseDraw parse_noise_draw(const std::string& name);

class ShTelemetry {
 public:
  // Keeps a reference to `atmosphere` (which must outlive this object; changes to its screens
  // are seen) and a copy of the geometry.
  ShTelemetry(const SystemGeometry& g, const FrozenFlowAtmosphere& atmosphere, int sim_oversampling,
              std::uint64_t noise_seed, bool noise = true, NoiseDraw draw = NoiseDraw::kGaussian);

  [[nodiscard]] Index n_slopes() const { return n_slopes_; }
  [[nodiscard]] int sim_oversampling() const { return os_; }
  [[nodiscard]] double frame_time(int k) const { return k / g_.frame_rate_hz(); }

  // One frame of slopes at time t seconds (slopes.size() == n_slopes()).
  void frame(double t, Eigen::Ref<Eigen::VectorXd> slopes) const;
  // The true aperture-plane OPD (metres) in direction d (NGS geometry) at time t on `nodes`
  // (out.size() == nodes.size(), row-major, x fastest).
  void science_phase(const Direction& d, double t, const Grid& nodes,
                     Eigen::Ref<Eigen::VectorXd> out) const;
  // Frames k = 0 .. n_frames - 1 at t = frame_time(k) (frozen flow only: a boiling
  // atmosphere is advanced frame by frame by its caller).
  [[nodiscard]] std::vector<Eigen::VectorXd> sequence(int n_frames) const;

 private:
  SystemGeometry g_;
  const FrozenFlowAtmosphere& atm_;
  int os_ = kDefaultSimOversampling;
  std::uint64_t noise_seed_ = 0;
  bool noise_ = true;
  NoiseDraw draw_ = NoiseDraw::kGaussian;
  // kPixels: per WFS, per valid subaperture, the expected spot image and its centre.
  struct Spot {
    SpotImage image;
    double cx = 0.0, cy = 0.0;
  };
  std::vector<std::vector<Spot>> spots_;
  Index n_slopes_ = 0;
  std::vector<Grid> nodes_;                 // per WFS: the aperture-plane sampling grid
  std::vector<Index> phase_offset_;         // per WFS: first node in the frame's phase buffer
  std::vector<int> row_wfs_;                // per node row of all WFS: its WFS
  std::vector<int> row_index_;              // ... and its row j within that WFS's grid
  std::vector<std::vector<double>> cells_;  // per WFS: gradient_cell_weights (empty: uniform)
  Index n_nodes_ = 0;
  // std::logic_error when a boiling atmosphere does not cover t (FrozenFlowAtmosphere::advance).
  void check_time(double t) const;
};

}  // namespace tomo::sim
