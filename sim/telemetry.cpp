#include "sim/telemetry.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

namespace tomo::sim {

const char* to_string(NoiseDraw d) { return d == NoiseDraw::kPixels ? "pixels" : "gaussian"; }

NoiseDraw parse_noise_draw(const std::string& name) {
  if (name == "gaussian") return NoiseDraw::kGaussian;
  if (name == "pixels") return NoiseDraw::kPixels;
  throw std::invalid_argument("noise draw: got '" + name +
                              "', expected gaussian (from the covariances) or pixels (the "
                              "centroider on spot images)");
}

ShTelemetry::ShTelemetry(const SystemGeometry& g, const FrozenFlowAtmosphere& atmosphere,
                         int sim_oversampling, std::uint64_t noise_seed, bool noise, NoiseDraw draw)
    : g_(g),
      atm_(atmosphere),
      os_(sim_oversampling),
      noise_seed_(noise_seed),
      noise_(noise),
      draw_(draw),
      n_slopes_(g.n_slopes()) {
  if (os_ < 1 || os_ > kMaxSimOversampling)
    throw std::invalid_argument("sim_oversampling: got " + std::to_string(os_) +
                                ", expected 1 to " + std::to_string(kMaxSimOversampling));
  if (!(g_.frame_rate_hz() > 0.0)) throw std::invalid_argument("telemetry: frame rate must be > 0");
  for (int w = 0; w < g_.n_wfs(); ++w) {
    nodes_.push_back(g_.wfs()[w].nodes(os_));
    cells_.push_back(gradient_cell_weights(g_.wfs()[w], os_));
    phase_offset_.push_back(n_nodes_);
    n_nodes_ += nodes_.back().size();
    for (int j = 0; j < nodes_.back().ny; ++j) {
      row_wfs_.push_back(w);
      row_index_.push_back(j);
    }
  }
  if (!noise_ || draw_ != NoiseDraw::kPixels) return;
  for (int w = 0; w < g_.n_wfs(); ++w) {
    const Wfs& wfs = g_.wfs()[w];
    if (!(wfs.noise.photons > 0.0))
      throw std::invalid_argument("noise draw pixels: wfs[" + std::to_string(w) +
                                  "].noise has no detector model (sigma_rad only), expected "
                                  "photons and its detector keys");
    std::vector<Spot> spots;
    for (int s = 0; s < wfs.n_valid(); ++s) {
      Spot spot{spot_image(wfs.noise, wfs.subap_x(s), wfs.subap_y(s)), 0.0, 0.0};
      const auto [cx, cy] = spot.image.centre();
      spot.cx = cx;
      spot.cy = cy;
      spots.push_back(std::move(spot));
    }
    spots_.push_back(std::move(spots));
  }
}

namespace {
// Below this many layer samples per frame, the geometric part runs on one thread.
constexpr double kParallelSamples = 1 << 16;
}  // namespace

void ShTelemetry::frame(double t, Eigen::Ref<Eigen::VectorXd> slopes) const {
  if (slopes.size() != n_slopes_) throw std::invalid_argument("telemetry: wrong slope vector size");
  check_time(t);
  std::vector<double> phase(static_cast<std::size_t>(n_nodes_));
  double* ph = phase.data();
  const int n_rows = static_cast<int>(row_wfs_.size());
  const bool parallel = double(n_nodes_) * atm_.n_layers() >= kParallelSamples;
#pragma omp parallel for schedule(static) if (parallel)
  for (int r = 0; r < n_rows; ++r) {
    const int w = row_wfs_[r];
    const int j = row_index_[r];
    const Grid& nodes = nodes_[w];
    const GuideStar& star = g_.wfs()[w].star;
    const double y = nodes.y(j);
    double* row = ph + phase_offset_[w] + Index(j) * nodes.nx;
    for (int i = 0; i < nodes.nx; ++i) row[i] = atm_.path(star, nodes.x(i), y, t);
  }
  // Trapezoidal edge rule (operators/sh_gradient.hpp).
  for (int w = 0; w < g_.n_wfs(); ++w) {
    const Wfs& wfs = g_.wfs()[w];
    const int side = nodes_[w].nx;
    const double* pw = ph + phase_offset_[w];
    const int nv = wfs.n_valid();
    double* out = slopes.data() + g_.wfs_slope_offset(w);
    const double inv_pitch = 1.0 / wfs.pitch_m;
    for (int s = 0; s < nv; ++s) {
      const int i0 = (wfs.valid_index[s] % wfs.n_subap) * os_;
      const int j0 = (wfs.valid_index[s] / wfs.n_subap) * os_;
      const double* p = pw + std::size_t(j0) * side + i0;
      double sx = 0.0, sy = 0.0;
      if (!cells_[w].empty()) {  // amplitude-weighted cells (core/geometry.hpp)
        const double* c = cells_[w].data() + std::size_t(s) * os_ * os_;
        for (int b = 0; b < os_; ++b) {
          const double* q = p + std::size_t(b) * side;
          for (int a = 0; a < os_; ++a) {
            const double d1 = q[a + side + 1] - q[a], d2 = q[a + 1] - q[a + side];
            sx += c[b * os_ + a] * (d1 + d2);
            sy += c[b * os_ + a] * (d1 - d2);
          }
        }
        out[s] = sx * 0.5 * os_ * inv_pitch;
        out[nv + s] = sy * 0.5 * os_ * inv_pitch;
        continue;
      }
      for (int k = 0; k <= os_; ++k) {
        const double tk = (k == 0 || k == os_ ? 0.5 : 1.0) / os_;
        sx += tk * (p[std::size_t(k) * side + os_] - p[std::size_t(k) * side]);
        sy += tk * (p[std::size_t(os_) * side + k] - p[k]);
      }
      out[s] = sx * inv_pitch;
      out[nv + s] = sy * inv_pitch;
    }
  }
  if (!noise_) return;
  const std::uint64_t seed = mix_seed(noise_seed_, std::bit_cast<std::uint64_t>(t));
  NormalGenerator normal(seed);
  if (draw_ == NoiseDraw::kPixels) {
    std::mt19937_64 photons(mix_seed(seed, 1));
    std::vector<double> counts;
    for (int w = 0; w < g_.n_wfs(); ++w) {
      const int nv = g_.wfs()[w].n_valid();
      double* out = slopes.data() + g_.wfs_slope_offset(w);
      for (int s = 0; s < nv; ++s) {
        const Spot& spot = spots_[std::size_t(w)][std::size_t(s)];
        const SpotImage& img = spot.image;
        double total = 0.0, sx = 0.0, sy = 0.0;
        for (int j = 0; j < img.n; ++j)
          for (int i = 0; i < img.n; ++i) {
            const double mean = img.counts[std::size_t(j) * img.n + i];
            std::poisson_distribution<long> poisson(mean);
            const double c =
                (mean > 0.0 ? double(poisson(photons)) : 0.0) + img.read_noise_e * normal();
            total += c;
            sx += c * img.x(i);
            sy += c * img.y(j);
          }
        out[s] += sx / total - spot.cx;
        out[nv + s] += sy / total - spot.cy;
      }
    }
    return;
  }
  for (int w = 0; w < g_.n_wfs(); ++w) {
    const Wfs& wfs = g_.wfs()[w];
    double* out = slopes.data() + g_.wfs_slope_offset(w);
    if (wfs.elongated()) {
      const int nv = wfs.n_valid();
      for (int s = 0; s < nv; ++s) {
        const SlopeCovariance c = wfs.covariance(s);
        const double a = std::sqrt(c.xx), b = c.xy / a, d = std::sqrt(c.yy - b * b);
        const double z1 = normal(), z2 = normal();
        out[s] += a * z1;
        out[nv + s] += b * z1 + d * z2;
      }
      continue;
    }
    const double sigma = wfs.noise.sigma_rad;
    for (Index k = 0; k < wfs.n_slopes(); ++k) out[k] += sigma * normal();
  }
}

void ShTelemetry::science_phase(const Direction& d, double t, const Grid& nodes,
                                Eigen::Ref<Eigen::VectorXd> out) const {
  if (out.size() != nodes.size()) throw std::invalid_argument("telemetry: wrong phase vector size");
  check_time(t);
  const GuideStar star{d, kInfinity};
  double* o = out.data();
  const bool parallel = double(nodes.size()) * atm_.n_layers() >= kParallelSamples;
#pragma omp parallel for schedule(static) if (parallel)
  for (int j = 0; j < nodes.ny; ++j) {
    const double y = nodes.y(j);
    for (int i = 0; i < nodes.nx; ++i)
      o[std::size_t(j) * nodes.nx + i] = atm_.path(star, nodes.x(i), y, t);
  }
}

void ShTelemetry::check_time(double t) const {
  if (!atm_.covers(t))
    throw std::logic_error("telemetry: time " + format_number(t) +
                           " s is outside the boiling atmosphere's keyframes: advance() it first");
}

std::vector<Eigen::VectorXd> ShTelemetry::sequence(int n_frames) const {
  std::vector<Eigen::VectorXd> frames;
  frames.reserve(std::size_t(std::max(0, n_frames)));
  for (int k = 0; k < n_frames; ++k) {
    frames.emplace_back(n_slopes_);
    frame(frame_time(k), frames.back());
  }
  return frames;
}

}  // namespace tomo::sim
