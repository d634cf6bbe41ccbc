#include "core/geometry.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/spot.hpp"
#include "core/turbulence.hpp"

namespace tomo {

double centroid_noise_rad(double photons, double read_noise_e, double spot_fwhm_rad,
                          double pixel_rad, int window_pixels) {
  // Centre of gravity of a Gaussian spot (sigma_s = FWHM / 2.3548):
  //   photon noise  var_ph = sigma_s^2 / N
  //   read noise    var_rn = ron^2 * pix^2 * sum_window(x^2) / N^2,
  //                 sum over an n x n window of x^2 (pixels from its centre) = n^2 (n^2 - 1) / 12.
  const double sigma_s = spot_fwhm_rad / (2.0 * std::sqrt(2.0 * std::log(2.0)));
  const double n = window_pixels;
  const double var_ph = sigma_s * sigma_s / photons;
  const double var_rn = read_noise_e * read_noise_e * pixel_rad * pixel_rad * n * n *
                        (n * n - 1.0) / 12.0 / (photons * photons);
  return std::sqrt(var_ph + var_rn);
}

double Wfs::mean_weight() const {
  if (!elongated()) return 1.0 / (noise.sigma_rad * noise.sigma_rad);
  double sum = 0.0;
  for (const SlopeCovariance& c : noise_covariance)
    sum += 0.5 * (c.xx + c.yy) / (c.xx * c.yy - c.xy * c.xy);
  return sum / double(noise_covariance.size());
}

Grid Wfs::nodes(int os) const {
  Grid g;
  g.dx = pitch_m / os;
  g.nx = g.ny = n_subap * os + 1;
  g.x0 = g.y0 = -0.5 * n_subap * pitch_m;
  return g;
}

double SystemGeometry::dx_m() const {
  double pitch = kInfinity;
  for (const WfsConfig& w : c_.wfs) pitch = std::min(pitch, w.pitch_m);
  return pitch / c_.oversampling;
}

Index SystemGeometry::layer_offset(int l) const {
  Index off = 0;
  for (int k = 0; k < l; ++k) off += grids_[k].size();
  return off;
}

Index SystemGeometry::n_unknowns() const { return layer_offset(n_layers()); }

Index SystemGeometry::wfs_slope_offset(int w) const {
  Index off = 0;
  for (int k = 0; k < w; ++k) off += wfs_[k].n_slopes();
  return off;
}

Index SystemGeometry::n_slopes() const { return wfs_slope_offset(n_wfs()); }

double illuminated_fraction(const Telescope& t, int n, double pitch, int i, int j) {
  // Midpoint rule on a 16 x 16 sub-grid of the subaperture: deterministic and accurate to
  // well under a percent of the area, which is all the valid-subaperture rule needs.
  constexpr int kSamples = 16;
  const double r_out = 0.5 * t.diameter_m;
  const double r_in = 0.5 * t.obstruction_m;
  const double x0 = -0.5 * n * pitch + i * pitch;
  const double y0 = -0.5 * n * pitch + j * pitch;
  // A subaperture clear of both edges of the annulus (its nearest and farthest points on the
  // same side of each circle, with a margin far above rounding) has all samples in or all out:
  // the sampling is needed on the edges only (O(n) of the n^2 subapertures).
  const double x1 = x0 + pitch, y1 = y0 + pitch;
  const double near =
      std::hypot(x0 > 0 ? x0 : (x1 < 0 ? -x1 : 0.0), y0 > 0 ? y0 : (y1 < 0 ? -y1 : 0.0));
  const double far =
      std::hypot(std::max(std::abs(x0), std::abs(x1)), std::max(std::abs(y0), std::abs(y1)));
  constexpr double kMargin = 1e-9;
  if (near > r_out * (1 + kMargin) || far < r_in * (1 - kMargin)) return 0.0;
  if (far < r_out * (1 - kMargin) && (r_in <= 0.0 || near > r_in * (1 + kMargin))) return 1.0;
  int inside = 0;
  for (int b = 0; b < kSamples; ++b) {
    for (int a = 0; a < kSamples; ++a) {
      const double x = x0 + (a + 0.5) * pitch / kSamples;
      const double y = y0 + (b + 0.5) * pitch / kSamples;
      const double r = std::hypot(x, y);
      if (r <= r_out && r >= r_in) ++inside;
    }
  }
  return static_cast<double>(inside) / (kSamples * kSamples);
}

namespace {

// Length of the overlap of cell c (of os per subaperture) with map pixel p (of m per
// subaperture), in units of 1 / (m os) subaperture.
long overlap(long c, long os, long p, long m) {
  return std::max(0L, std::min((c + 1) * m, (p + 1) * os) - std::max(c * m, p * os));
}

void check_amplitude(const WfsConfig& w) {
  const long side = w.amplitude_side;
  if (side < w.n_subap || side % w.n_subap != 0 ||
      w.amplitude.size() != std::size_t(side) * std::size_t(side))
    throw std::invalid_argument("geometry: a pupil amplitude map of " +
                                std::to_string(w.amplitude.size()) + " values, side " +
                                std::to_string(side) + ", for " + std::to_string(w.n_subap) +
                                " subapertures across");
  for (double a : w.amplitude)
    if (!(a >= 0.0 && std::isfinite(a)))
      throw std::invalid_argument("geometry: a pupil amplitude that is negative or not finite");
}

}  // namespace

double amplitude_fraction(const WfsConfig& w, int i, int j) {
  const int m = w.amplitude_side / w.n_subap;
  const double peak = *std::max_element(w.amplitude.begin(), w.amplitude.end());
  if (!(peak > 0.0)) return 0.0;
  double sum = 0.0;
  for (int b = 0; b < m; ++b)
    for (int a = 0; a < m; ++a)
      sum += w.amplitude[std::size_t(j * m + b) * w.amplitude_side + std::size_t(i * m + a)];
  return sum / (double(m) * m * peak);
}

std::vector<double> gradient_cell_weights(const Wfs& w, int os) {
  if (w.amplitude.empty()) return {};
  check_amplitude(w);
  const long m = w.amplitude_side / w.n_subap;
  const std::size_t cells = std::size_t(os) * os;
  std::vector<double> weights(cells * w.valid_index.size(), 0.0);
  for (std::size_t s = 0; s < w.valid_index.size(); ++s) {
    const long i = w.valid_index[s] % w.n_subap;
    const long j = w.valid_index[s] / w.n_subap;
    double* cell = weights.data() + s * cells;
    double total = 0.0;
    for (long b = 0; b < os; ++b) {
      for (long a = 0; a < os; ++a) {
        const long cx = i * os + a, cy = j * os + b;  // the cell on the WFS's cell grid
        double sum = 0.0;
        for (long py = cy * m / os; py < ((cy + 1) * m + os - 1) / os; ++py)
          for (long px = cx * m / os; px < ((cx + 1) * m + os - 1) / os; ++px)
            sum += w.amplitude[std::size_t(py) * w.amplitude_side + std::size_t(px)] *
                   double(overlap(cx, os, px, m) * overlap(cy, os, py, m));
        cell[b * os + a] = sum;
        total += sum;
      }
    }
    if (!(total > 0.0))
      throw std::invalid_argument("geometry: valid subaperture (" + std::to_string(i) + ", " +
                                  std::to_string(j) + ") has no light in the pupil amplitude map");
    for (std::size_t c = 0; c < cells; ++c) cell[c] /= total;
  }
  return weights;
}

const char* to_string(SlopeOrder o) { return o == SlopeOrder::kXyxy ? "xyxy" : "xxyy"; }

namespace {

void mark_valid_subapertures(const Telescope& t, Wfs& w) {
  const int n = w.n_subap;
  const bool given = !w.valid_map.empty();
  if (given && w.valid_map.size() != std::size_t(n) * n)
    throw std::invalid_argument("geometry: a valid-subaperture map of " +
                                std::to_string(w.valid_map.size()) + " flags for " +
                                std::to_string(n) + " x " + std::to_string(n) + " subapertures");
  if (!w.amplitude.empty()) check_amplitude(w);
  w.valid.assign(std::size_t(n) * n, 0);
  w.valid_index.clear();
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const double light = given                 ? 0.0
                           : w.amplitude.empty() ? illuminated_fraction(t, n, w.pitch_m, i, j)
                                                 : amplitude_fraction(w, i, j);
      if (given ? w.valid_map[std::size_t(j) * n + i] != 0 : light >= w.valid_threshold) {
        w.valid[std::size_t(j) * n + i] = 1;
        w.valid_index.push_back(j * n + i);
      }
    }
  }
}

// Bounding box, on one layer, of the footprint of one beam.
struct Box {
  double xmin = kInfinity, xmax = -kInfinity, ymin = kInfinity, ymax = -kInfinity;
  void add(double x, double y) {
    xmin = std::min(xmin, x);
    xmax = std::max(xmax, x);
    ymin = std::min(ymin, y);
    ymax = std::max(ymax, y);
  }
};

void add_footprint(Box& box, double half_width, double cone, double cx, double cy) {
  box.add(cx - half_width * cone, cy - half_width * cone);
  box.add(cx + half_width * cone, cy + half_width * cone);
}

}  // namespace

void SystemGeometry::check_and_mark() {
  if (c_.wfs.empty()) throw std::invalid_argument("geometry: no wavefront sensor");
  if (c_.layers.empty()) throw std::invalid_argument("geometry: no reconstruction layer");
  if (c_.offsets_frames.empty() || c_.offsets_frames.front() != 0)
    throw std::invalid_argument("geometry: time offsets must start with 0");
  if (!(c_.frame_rate_hz > 0.0)) throw std::invalid_argument("geometry: frame rate must be > 0");
  if (c_.oversampling < 1) throw std::invalid_argument("geometry: oversampling must be >= 1");
  wfs_.clear();
  for (const WfsConfig& config : c_.wfs) {
    Wfs w;
    static_cast<WfsConfig&>(w) = config;
    mark_valid_subapertures(c_.telescope, w);
    if (w.n_valid() == 0) throw std::invalid_argument("geometry: a WFS has no valid subaperture");
    (void)gradient_cell_weights(w, 1);  // throws if a valid subaperture has no light
    if (w.noise.elongation.on) {
      const std::string key = "wfs[" + std::to_string(wfs_.size()) + "].";
      if (!w.star.is_lgs())
        throw std::invalid_argument(key + "noise.elongation: an NGS, expected an LGS WFS");
      try {
        w.noise_covariance = elongated_covariances(w);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(key + e.what());
      }
      // sigma_rad: the rms over the subapertures and both axes.
      double sum = 0.0;
      for (const SlopeCovariance& c : w.noise_covariance) sum += 0.5 * (c.xx + c.yy);
      w.noise.sigma_rad = std::sqrt(sum / w.n_valid());
      c_.wfs[wfs_.size()].noise.sigma_rad = w.noise.sigma_rad;
    }
    wfs_.push_back(std::move(w));
  }
  if (c_.science.empty()) c_.science.push_back(Direction{});
  if (std::isfinite(c_.cone_range_m))
    for (const Layer& layer : c_.layers)
      if (layer.altitude_m >= c_.cone_range_m)
        throw std::invalid_argument("geometry: a layer at or above the cone-coordinate range");
}

SystemGeometry::SystemGeometry(GeometryConfig config) : c_(std::move(config)) {
  check_and_mark();
  for (std::size_t l = 0; l < c_.layers.size(); ++l) {
    const Layer& layer = c_.layers[l];
    const double h = layer.altitude_m;
    const double dx = dx_m() * grid_scale(int(l));
    Box box;
    for (const Wfs& w : wfs_) {
      const double half = 0.5 * w.n_subap * w.pitch_m;
      const double cone = w.star.cone(h);
      for (int k = 0; k < n_offsets(); ++k) {
        const double tau = offset_s(k);
        add_footprint(box, half, cone, h * w.star.direction.x_rad + layer.wind_x_ms * tau,
                      h * w.star.direction.y_rad + layer.wind_y_ms * tau);
      }
    }
    const double half_pupil = 0.5 * c_.telescope.diameter_m;
    for (const Direction& s : c_.science)
      add_footprint(box, half_pupil, 1.0, h * s.x_rad, h * s.y_rad);
    // One spare node on each side: bilinear interpolation needs nodes i and i + 1.
    const double extent = std::max(box.xmax - box.xmin, box.ymax - box.ymin) / dx;
    if (!(extent < 1e5)) {
      std::ostringstream s;
      s << "layer " << l << " would need a grid of " << extent << " nodes per side, over "
        << extent * extent * 8.0 / double(1 << 30) << " GiB";
      throw std::length_error(s.str());
    }
    Grid grid;
    grid.dx = dx;
    grid.x0 = dx * (std::floor(box.xmin / dx + 1e-9) - 1.0);
    grid.y0 = dx * (std::floor(box.ymin / dx + 1e-9) - 1.0);
    grid.nx = static_cast<int>(std::ceil((box.xmax - grid.x0) / dx - 1e-9)) + 2;
    grid.ny = static_cast<int>(std::ceil((box.ymax - grid.y0) / dx - 1e-9)) + 2;
    grids_.push_back(grid);
  }
}

SystemGeometry::SystemGeometry(GeometryConfig config, const SystemGeometry& grids_of)
    : c_(std::move(config)) {
  check_and_mark();
  if (n_layers() != grids_of.n_layers())
    throw std::invalid_argument("geometry: " + std::to_string(n_layers()) +
                                " layers on the grids of a geometry of " +
                                std::to_string(grids_of.n_layers()));
  for (int l = 0; l < n_layers(); ++l)
    if (dx_m() * grid_scale(l) != grids_of.grids()[l].dx)
      throw std::invalid_argument("geometry: layer " + std::to_string(l) +
                                  "'s grid spacing differs from the one of the grids given "
                                  "(altitude, pitch, oversampling or cone coordinates changed)");
  grids_ = grids_of.grids();
}

std::size_t solver_memory_bytes(const SystemGeometry& g, std::size_t scalar_bytes) {
  // Solver vectors: x, b, r, z, p, q and the warm start (7 of them);
  // per WFS and offset two node buffers; the slope history; the preconditioner's spectra
  // (one complex value per unknown and per pair of layers, counted at its upper bound).
  const std::size_t n = g.n_unknowns();
  std::size_t nodes = 0;
  for (const Wfs& w : g.wfs()) nodes += std::size_t(w.nodes(g.oversampling()).size());
  const std::size_t per_grid = n / std::max(1, g.n_layers());
  const std::size_t spectra = 2 * per_grid * g.n_layers() * g.n_layers();
  const std::size_t words = 7 * n + 2 * nodes * g.n_offsets() +
                            std::size_t(g.n_slopes()) * (g.offsets_frames().back() + 1) + spectra;
  return words * scalar_bytes;
}

double expected_slope_rms(const SystemGeometry& g, int w) {
  const Wfs& wfs = g.wfs()[std::size_t(w)];
  double variance = wfs.noise.sigma_rad * wfs.noise.sigma_rad;
  for (const Layer& layer : g.layers()) {
    const double c = wfs.star.cone(layer.altitude_m);
    variance += std::pow(c, 5.0 / 3.0) * gtilt_variance(wfs.pitch_m, g.r0_m(), layer.cn2_fraction);
  }
  return std::sqrt(variance);
}

}  // namespace tomo
