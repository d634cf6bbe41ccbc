// Geometry of a tomographic AO system: telescope, layers, wavefront sensors, guide stars,
// science directions, time offsets and the reconstruction grids derived from them.
//
// All values are SI (metres, radians, seconds); configuration units are converted in
// core/config.cpp only. Grids are row-major with the x index fastest.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/types.hpp"

namespace tomo {

// A regular 2-D grid of nodes: node (i, j) sits at (x0 + i*dx, y0 + j*dx); linear index j*nx + i.
struct Grid {
  double x0 = 0.0;
  double y0 = 0.0;
  double dx = 1.0;
  int nx = 0;
  int ny = 0;

  [[nodiscard]] Index size() const { return Index(nx) * ny; }
  [[nodiscard]] double x(int i) const { return x0 + i * dx; }
  [[nodiscard]] double y(int j) const { return y0 + j * dx; }
};

struct Telescope {
  double diameter_m = 0.0;
  double obstruction_m = 0.0;  // diameter of the central obstruction
};

// A direction on the sky: small angles along x and y, radians.
struct Direction {
  double x_rad = 0.0;
  double y_rad = 0.0;
};

struct GuideStar {
  Direction direction;
  double range_m = kInfinity;  // infinity: natural guide star

  [[nodiscard]] bool is_lgs() const { return std::isfinite(range_m); }
  // Cone-effect scale (1 - h/H) of the footprint at altitude h; 1 for an NGS.
  [[nodiscard]] double cone(double altitude_m) const {
    return is_lgs() ? 1.0 - altitude_m / range_m : 1.0;
  }
};

// The elongation of a sodium LGS spot (core/spot.hpp): the sodium layer's profile (the
// paper's truncated Gaussian) and the launch telescope's position in the pupil.
struct SodiumElongation {
  bool on = false;
  double altitude_m = 88e3;   // centre of the sodium layer above the telescope
  double half_width_m = 5e3;  // the profile's sigma, and its truncation
  double launch_x_m = 0.0;    // the launch telescope's position in the pupil
  double launch_y_m = 0.0;
};

// The noise covariance of one subaperture's (sx, sy), rad^2.
struct SlopeCovariance {
  double xx = 0.0, xy = 0.0, yy = 0.0;
};

// Slope noise of one WFS, and where it came from (kept for reports).
struct SlopeNoise {
  double sigma_rad = 0.0;       // rms per slope axis, radians of angle of arrival (elongated:
                                // the rms over the valid subapertures and both axes)
  double photons = 0.0;         // photo-electrons per subaperture per frame (0: sigma given)
  double read_noise_e = 0.0;    // rms read noise per pixel, electrons
  double spot_fwhm_rad = 0.0;   // spot size used by the centroid-noise model
  double pixel_rad = 0.0;       // pixel scale
  int window_pixels = 0;        // centroiding window, pixels per side
  SodiumElongation elongation;  // on: a 2x2 covariance per subaperture (Wfs::noise_covariance)
};

// Centre-of-gravity slope noise, radians rms per axis, of a Gaussian spot of the given FWHM
// with `photons` detected photo-electrons in a window of n x n pixels of size `pixel_rad`
// with `read_noise_e` electrons rms per pixel (docs/physics.md, "Slope noise").
double centroid_noise_rad(double photons, double read_noise_e, double spot_fwhm_rad,
                          double pixel_rad, int window_pixels);

// The order of one WFS's slopes in a file: all x then all y of its valid subapertures (the
// engine's), or x, y of each valid subaperture in turn.
enum class SlopeOrder { kXxyy, kXyxy };
const char* to_string(SlopeOrder o);

// One wavefront sensor as configured.
struct WfsConfig {
  int n_subap = 0;       // subapertures across the pupil
  double pitch_m = 0.0;  // subaperture side = D / n_subap
  GuideStar star;
  double valid_threshold = 0.5;  // minimum illuminated fraction of a valid subaperture
  // The instrument's valid subapertures, n_subap^2 flags (x fastest, row 0 at the lowest y),
  // which replace the threshold rule; empty: the rule.
  std::vector<std::uint8_t> valid_map;
  // The order of this WFS's slopes in the files it reads that do not state theirs (none: the
  // engine's, xxyy).
  std::optional<SlopeOrder> slope_order;
  // The pupil amplitude this WFS sees, amplitude_side^2 values >= 0 (x fastest, row 0 at the
  // lowest y) over its n_subap x n_subap subapertures, amplitude_side a multiple of n_subap:
  // the weights of each slope's average gradient (gradient_cell_weights) and, without a
  // valid-subaperture map, the light of the threshold rule (a subaperture's mean amplitude
  // over the map's maximum). Empty: the telescope pupil, uniform.
  std::vector<double> amplitude;
  int amplitude_side = 0;
  SlopeNoise noise;
};

// A wavefront sensor of a geometry: its configuration and its valid subapertures.
struct Wfs : WfsConfig {
  std::vector<std::uint8_t> valid;  // n_subap^2 flags, x fastest
  std::vector<int> valid_index;     // linear indices (j*n + i) of the valid subapertures
  // With elongated spots, the noise covariance of each valid subaperture (core/spot.hpp);
  // empty: isotropic, noise.sigma_rad^2 on both axes.
  std::vector<SlopeCovariance> noise_covariance;

  [[nodiscard]] bool elongated() const { return !noise_covariance.empty(); }
  // The noise covariance of valid subaperture s.
  [[nodiscard]] SlopeCovariance covariance(int s) const {
    if (elongated()) return noise_covariance[std::size_t(s)];
    const double v = noise.sigma_rad * noise.sigma_rad;
    return {v, 0.0, v};
  }
  // The mean over the valid subapertures of the inverse covariance's mean diagonal,
  // (W_xx + W_yy) / 2 with W = C^-1: 1/sigma^2 for isotropic noise (what a preconditioner that
  // takes one weight per WFS uses).
  [[nodiscard]] double mean_weight() const;
  // The centre of valid subaperture s in the pupil, m.
  [[nodiscard]] double subap_x(int s) const {
    return (valid_index[std::size_t(s)] % n_subap + 0.5 - 0.5 * n_subap) * pitch_m;
  }
  [[nodiscard]] double subap_y(int s) const {
    return (valid_index[std::size_t(s)] / n_subap + 0.5 - 0.5 * n_subap) * pitch_m;
  }

  [[nodiscard]] int n_valid() const { return static_cast<int>(valid_index.size()); }
  [[nodiscard]] Index n_slopes() const { return 2 * Index(n_valid()); }
  // Aperture-plane sampling nodes with `os` intervals per subaperture, centred on the pupil.
  [[nodiscard]] Grid nodes(int os) const;
};

struct Layer {
  double altitude_m = 0.0;
  double cn2_fraction = 0.0;
  double wind_x_ms = 0.0;
  double wind_y_ms = 0.0;
};

// What a geometry is made from: the telescope, the model of the turbulence the reconstructor
// assumes (its layers, their winds and Cn2 fractions, r0 and L0), the wavefront sensors, the
// science directions, the time offsets and the reconstruction grid's parameters. The
// simulated atmosphere is not part of it (sim/, AtmosphereConfig in core/config.hpp).
struct GeometryConfig {
  std::string name = "unnamed";
  Telescope telescope;
  double r0_m = 0.156;          // Fried parameter at 500 nm, whole atmosphere (the prior)
  double outer_scale_m = 30.0;  // von Karman outer scale (the exact prior of tomo analytic)
  double frame_rate_hz = 800.0;
  std::vector<Layer> layers;  // the reconstruction layers
  std::vector<WfsConfig> wfs;
  std::vector<Direction> science;         // none: one direction, on axis
  std::vector<int> offsets_frames = {0};  // frames in the past; first is 0, ascending
  int oversampling = 1;                   // reconstruction grid points per subaperture side
  double epsilon = 1e-4;  // Tikhonov term eps_l = epsilon * alpha_l^2 (laplacian.hpp)
  // Cone coordinates: layer l's grid spacing is dx (1 - h_l / cone_range_m), so that an LGS at
  // that range sees every layer as a pure shift (no scaling). Infinity: plain grids, spacing
  // dx on every layer.
  double cone_range_m = kInfinity;
};

// A complete geometry: a GeometryConfig with the valid subapertures of every WFS and the
// reconstruction grids, which cover every ray footprint (all WFS at all time offsets, and the
// science directions) plus the interpolation support. It is a value: built whole by its
// constructor, read through const accessors, never edited. Another geometry is made from an
// edited copy of config().
class SystemGeometry {
 public:
  // Throws std::invalid_argument on an impossible geometry and std::length_error when a grid
  // would be absurdly large.
  explicit SystemGeometry(GeometryConfig config);
  // The same on the grids of `grids_of` (an update of winds, Cn2 fractions or noise; a
  // single time-step geometry on the grids of a multi time-step one): the layers must be as
  // many, with the same grid spacings, or std::invalid_argument. A footprint that leaves the
  // grids is refused where the ray tracing is built (RayTrace).
  SystemGeometry(GeometryConfig config, const SystemGeometry& grids_of);

  [[nodiscard]] const GeometryConfig& config() const { return c_; }
  [[nodiscard]] const std::string& name() const { return c_.name; }
  [[nodiscard]] const Telescope& telescope() const { return c_.telescope; }
  [[nodiscard]] double r0_m() const { return c_.r0_m; }
  [[nodiscard]] double outer_scale_m() const { return c_.outer_scale_m; }
  [[nodiscard]] double frame_rate_hz() const { return c_.frame_rate_hz; }
  [[nodiscard]] const std::vector<Layer>& layers() const { return c_.layers; }
  [[nodiscard]] const std::vector<Wfs>& wfs() const { return wfs_; }
  [[nodiscard]] const std::vector<Direction>& science() const { return c_.science; }
  [[nodiscard]] const std::vector<int>& offsets_frames() const { return c_.offsets_frames; }
  [[nodiscard]] int oversampling() const { return c_.oversampling; }
  [[nodiscard]] double epsilon() const { return c_.epsilon; }
  [[nodiscard]] double cone_range_m() const { return c_.cone_range_m; }
  [[nodiscard]] const std::vector<Grid>& grids() const { return grids_; }  // one per layer

  [[nodiscard]] int n_layers() const { return static_cast<int>(c_.layers.size()); }
  [[nodiscard]] int n_wfs() const { return static_cast<int>(wfs_.size()); }
  [[nodiscard]] int n_offsets() const { return static_cast<int>(c_.offsets_frames.size()); }
  [[nodiscard]] double offset_s(int k) const { return c_.offsets_frames[k] / c_.frame_rate_hz; }
  [[nodiscard]] double dx_m() const;  // aperture-plane grid spacing (pitch / oversampling)
  // Spacing of layer l's grid relative to dx_m(): 1 - h_l / cone_range_m (1 for plain grids).
  [[nodiscard]] double grid_scale(int l) const {
    return std::isfinite(c_.cone_range_m) ? 1.0 - c_.layers[l].altitude_m / c_.cone_range_m : 1.0;
  }
  [[nodiscard]] Index n_unknowns() const;
  [[nodiscard]] Index layer_offset(int l) const;  // first unknown of layer l in the stacked x
  [[nodiscard]] Index n_slopes() const;           // one frame, all WFS
  [[nodiscard]] Index wfs_slope_offset(int w) const;

 private:
  void check_and_mark();  // the checks and the valid subapertures of both constructors
  GeometryConfig c_;
  std::vector<Wfs> wfs_;
  std::vector<Grid> grids_;
};

// Illuminated fraction of subaperture (i, j) of an n x n grid of pitch d on an annular pupil.
double illuminated_fraction(const Telescope& t, int n, double pitch, int i, int j);
// Subaperture (i, j)'s mean pupil amplitude over the map's maximum (w.amplitude not empty).
double amplitude_fraction(const WfsConfig& w, int i, int j);

// The weights of the os x os cells of each valid subaperture of `w` in its slopes: a slope is
// the weighted mean of the cells' Fried gradients,
//
//   sx = sum_c a_c (p10 + p11 - p00 - p01) / (2 h),   h = pitch / os   (sy likewise),
//
// a_c the pupil amplitude averaged over cell c (area overlap with the map's pixels) and
// normalised to sum 1 over the subaperture. Layout: n_valid blocks of os^2, cell (a, b) at
// b os + a (a along x). Uniform weights 1/os^2 give exactly the trapezoidal edge rule of
// operators/sh_gradient.hpp, so an empty result (w has no amplitude map) means that rule.
// Throws std::invalid_argument when a valid subaperture has no light.
std::vector<double> gradient_cell_weights(const Wfs& w, int os);

// Bytes the solver needs for one precision (vectors, node buffers, slope history).
std::size_t solver_memory_bytes(const SystemGeometry& g, std::size_t scalar_bytes);

// The expected rms of one slope axis of WFS w, radians: sqrt(noise^2 + turbulence), the
// turbulence the G-tilt of each model layer over the subaperture's footprint on it (side
// d c_l, c_l the cone factor; the pupil-plane slope is c_l times the layer's, so the layer
// gives c_l^(5/3) gtilt_variance(d)), with the model's r0 (core/turbulence.hpp).
double expected_slope_rms(const SystemGeometry& g, int w);

}  // namespace tomo
