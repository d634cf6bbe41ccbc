#include "estimation/wind.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/config.hpp"
#include "fft/fft_size.hpp"
#include "fft/fftw_plan.hpp"

namespace tomo::wind {

// One real pad x pad transform each way, planned once on its own buffers (FFTW_ESTIMATE,
// under the engine's planner lock: fft/fftw_plan.hpp).
struct PatternVelocity::Fft {
  int pad;
  FftwBuffer<double> real;
  FftwBuffer<std::complex<double>> spectrum;
  FftwPlan2d<double> plan;
  explicit Fft(int p)
      : pad(p),
        real(std::size_t(p) * p),
        spectrum(std::size_t(p) * (p / 2 + 1)),
        plan(p, p, 1, real.data(), spectrum.data(), 1) {}
  [[nodiscard]] std::size_t n_spectrum() const { return spectrum.size(); }
};

PatternVelocity::PatternVelocity(int n, double dx_m, double frame_rate_hz,
                                 std::vector<int> delays_frames)
    : n_(n),
      pad_(fft_friendly_size(2 * n, 8)),
      dx_(dx_m),
      rate_(frame_rate_hz),
      delays_(std::move(delays_frames)) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("wind: " + what); };
  if (n < 4)
    fail("window of " + std::to_string(n) + " x " + std::to_string(n) +
         " nodes: expected at least 4 x 4");
  if (!(dx_m > 0)) fail("node spacing " + format_number(dx_m) + " m: expected > 0");
  if (!(frame_rate_hz > 0))
    fail("frame rate " + format_number(frame_rate_hz) + " Hz: expected > 0");
  if (delays_.empty()) fail("no delay: expected at least one");
  std::sort(delays_.begin(), delays_.end());
  if (delays_.front() < 1)
    fail("delay of " + std::to_string(delays_.front()) + " frames: expected >= 1");
  if (const auto twice = std::adjacent_find(delays_.begin(), delays_.end()); twice != delays_.end())
    fail("delay of " + std::to_string(*twice) + " frames given twice: expected distinct delays");
  fft_ = std::make_unique<Fft>(pad_);
  const std::size_t m = fft_->n_spectrum();
  ring_.assign(std::size_t(delays_.back()) + 1, std::vector<std::complex<float>>(2 * m));
  cross_.assign(delays_.size() + 1, std::vector<std::complex<double>>(m));
  pairs_.assign(delays_.size() + 1, 0);
}

PatternVelocity::~PatternVelocity() = default;

void PatternVelocity::add(const double* w) {
  const std::size_t m = fft_->n_spectrum();
  std::vector<std::complex<float>>& slot = ring_[std::size_t(frames_ % long(ring_.size()))];
  // x gradients ((n - 1) x n) and y gradients (n x (n - 1)), each less its mean (the window's
  // tilt, which would only add a pedestal to the maps), zero-padded to pad x pad.
  for (int axis = 0; axis < 2; ++axis) {
    const int nx = axis == 0 ? n_ - 1 : n_, ny = axis == 0 ? n_ : n_ - 1;
    const int step = axis == 0 ? 1 : n_;
    double mean = 0;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) mean += w[j * n_ + i + step] - w[j * n_ + i];
    mean /= double(nx) * ny;
    double* real = fft_->real.data();
    std::fill(real, real + std::size_t(pad_) * pad_, 0.0);
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        real[std::size_t(j) * pad_ + i] = w[j * n_ + i + step] - w[j * n_ + i] - mean;
    fft_->plan.forward();
    const std::complex<double>* spectrum = fft_->spectrum.data();
    for (std::size_t k = 0; k < m; ++k) slot[axis * m + k] = std::complex<float>(spectrum[k]);
  }
  // Cross-spectra with the frame `delay` before (index 0: with itself).
  for (std::size_t d = 0; d <= delays_.size(); ++d) {
    const long delay = d == 0 ? 0 : delays_[d - 1];
    if (frames_ < delay) continue;
    // cross += conj(past) now, on both axes, in real arithmetic (std::complex's operator*
    // checks for infinities and NaN at every product; what that cost is in bench/RESULTS.md).
    const float* p = reinterpret_cast<const float*>(
        ring_[std::size_t((frames_ - delay) % long(ring_.size()))].data());
    const float* q = reinterpret_cast<const float*>(slot.data());
    double* c = reinterpret_cast<double*>(cross_[d].data());
    for (std::size_t k = 0; k < 2 * m; k += 2) {
      const std::size_t y = 2 * m + k;  // the y gradients' spectrum follows the x one's
      c[k] += double(p[k] * q[k] + p[k + 1] * q[k + 1] + p[y] * q[y] + p[y + 1] * q[y + 1]);
      c[k + 1] += double(p[k] * q[k + 1] - p[k + 1] * q[k] + p[y] * q[y + 1] - p[y + 1] * q[y]);
    }
    ++pairs_[d];
  }
  ++frames_;
}

PatternVelocity::Estimate PatternVelocity::estimate() const {
  if (pairs_[1] == 0) throw std::logic_error("wind: fewer frames than the shortest delay plus one");
  const int half = n_ / 2;
  // The normalised map C(D) for |Dx|, |Dy| <= n/2 (side 2 half + 1, D = 0 at the centre).
  const int side = 2 * half + 1;
  auto map = [&](std::size_t d) {
    std::copy(cross_[d].begin(), cross_[d].end(), fft_->spectrum.data());
    fft_->plan.inverse();
    const double* real = fft_->real.data();
    std::vector<double> c(std::size_t(side) * side);
    for (int dy = -half; dy <= half; ++dy)
      for (int dx = -half; dx <= half; ++dx) {
        const double count = double(n_ - 1 - std::abs(dx)) * (n_ - std::abs(dy)) +
                             double(n_ - std::abs(dx)) * (n_ - 1 - std::abs(dy));
        const double v = real[std::size_t((dy + pad_) % pad_) * pad_ + (dx + pad_) % pad_];
        c[std::size_t(dy + half) * side + (dx + half)] =
            v / (double(pad_) * pad_ * count * double(pairs_[d]));
      }
    return c;
  };
  const double zero = map(0)[std::size_t(half) * side + half];
  Estimate e;
  e.map_side = side;
  std::vector<bool> inside;
  for (std::size_t d = 1; d <= delays_.size(); ++d) {
    if (pairs_[d] == 0) continue;
    const std::vector<double> c = map(d);
    const auto best = std::size_t(std::max_element(c.begin(), c.end()) - c.begin());
    const int bx = int(best % side), by = int(best / side);
    // A parabola through the peak and its two neighbours, on each axis.
    auto refine = [&](int i, int j, int di, int dj) {
      const int i0 = i - di, j0 = j - dj, i1 = i + di, j1 = j + dj;
      if (i0 < 0 || j0 < 0 || i1 >= side || j1 >= side) return 0.0;
      const double a = c[std::size_t(j0) * side + i0], b = c[std::size_t(j) * side + i];
      const double f = c[std::size_t(j1) * side + i1];
      const double curvature = a - 2 * b + f;
      return curvature < 0 ? 0.5 * (a - f) / curvature : 0.0;
    };
    const double px = bx - half + refine(bx, by, 1, 0), py = by - half + refine(bx, by, 0, 1);
    e.delays_frames.push_back(delays_[d - 1]);
    e.shift_x_m.push_back(px * dx_);
    e.shift_y_m.push_back(py * dx_);
    e.peak_correlation.push_back(zero > 0 ? c[best] / zero : 0.0);
    e.maps.push_back(c);
    for (double& v : e.maps.back()) v = zero > 0 ? v / zero : 0.0;
    // A peak on the edge of the search region may belong to a shift beyond it.
    const bool edge = std::abs(bx - half) >= half || std::abs(by - half) >= half;
    inside.push_back(!edge);
    e.used.push_back(!edge && std::hypot(px, py) >= kMinShiftNodes);
  }
  // The fit: the delays whose peak moved far enough inside the search region; if none did,
  // the longest delay whose peak is inside, or else the shortest.
  e.reliable = std::find(e.used.begin(), e.used.end(), true) != e.used.end();
  if (!e.reliable) {
    const auto last_inside = std::find(inside.rbegin(), inside.rend(), true);
    if (last_inside != inside.rend())
      e.used[std::size_t(inside.rend() - last_inside) - 1] = true;
    else
      e.used.front() = true;
  }
  // The decay: least squares of log p = log p0 - r tau over the peaks inside the region.
  {
    double n = 0, st = 0, sl = 0, stt2 = 0, stl = 0;
    for (std::size_t k = 0; k < inside.size(); ++k) {
      if (!inside[k] || !(e.peak_correlation[k] > 0)) continue;
      const double tau = e.delays_frames[k] / rate_, lp = std::log(e.peak_correlation[k]);
      n += 1;
      st += tau;
      sl += lp;
      stt2 += tau * tau;
      stl += tau * lp;
    }
    const double det = n * stt2 - st * st;
    if (n >= 2 && det > 0) {
      const double slope = (n * stl - st * sl) / det;
      e.decay_rate_per_s = -slope;
      e.decay_intercept = std::exp((sl - slope * st) / n);
      e.decay_fitted = true;
    } else if (n == 1) {
      e.decay_intercept = std::exp(sl);
    }
  }
  double stt = 0, stx = 0, sty = 0;
  for (std::size_t k = 0; k < e.used.size(); ++k) {
    if (!e.used[k]) continue;
    const double tau = e.delays_frames[k] / rate_;
    stt += tau * tau;
    stx += tau * e.shift_x_m[k];
    sty += tau * e.shift_y_m[k];
  }
  e.vx_ms = stx / stt;
  e.vy_ms = sty / stt;
  return e;
}

TimeStep choose_time_step(const std::vector<double>& rates, const std::vector<double>& fractions,
                          double frame_rate_hz, double threshold, double min_fraction,
                          double max_dt_s) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("time step: " + what); };
  if (rates.size() != fractions.size())
    fail(std::to_string(rates.size()) + " rates and " + std::to_string(fractions.size()) +
         " fractions: expected one of each per layer");
  if (!(threshold > 0 && threshold < 1))
    fail("threshold " + format_number(threshold) + ": expected a decay ratio in (0, 1)");
  if (!(frame_rate_hz > 0) || !std::isfinite(frame_rate_hz))
    fail("frame rate " + format_number(frame_rate_hz) + " Hz: expected > 0");
  if (!(max_dt_s > 0) || !std::isfinite(max_dt_s))
    fail("max_dt_s " + format_number(max_dt_s) + ": expected > 0");
  if (!(min_fraction >= 0 && min_fraction <= 1))
    fail("min_fraction " + format_number(min_fraction) + ": expected a fraction from 0 to 1");
  TimeStep t;
  t.dt_s = max_dt_s;
  for (std::size_t l = 0; l < rates.size(); ++l) {
    if (!(rates[l] >= 0) || !std::isfinite(rates[l]))
      fail("layer " + std::to_string(l) + " rate " + format_number(rates[l]) +
           " 1/s: expected >= 0");
    if (!(fractions[l] >= 0) || !std::isfinite(fractions[l]))
      fail("layer " + std::to_string(l) + " fraction " + format_number(fractions[l]) +
           ": expected >= 0");
    if (fractions[l] < min_fraction || rates[l] == 0) continue;
    const double dt = std::log(1 / threshold) / rates[l];
    if (dt < t.dt_s) {
      t.dt_s = dt;
      t.limiting_layer = int(l);
    }
  }
  t.frames = std::max(1, int(std::floor(t.dt_s * frame_rate_hz + 1e-9)));
  t.dt_s = t.frames / frame_rate_hz;
  return t;
}

PreviousSteps choose_previous_steps(const std::vector<double>& speeds,
                                    const std::vector<double>& dx,
                                    const std::vector<double>& fractions, const TimeStep& dt,
                                    int max_steps, double min_fraction, double min_shift_nodes) {
  auto fail = [](const std::string& what) {
    throw std::invalid_argument("previous steps: " + what);
  };
  if (speeds.size() != fractions.size() || dx.size() != fractions.size())
    fail(std::to_string(speeds.size()) + " speeds, " + std::to_string(dx.size()) +
         " spacings and " + std::to_string(fractions.size()) +
         " fractions: expected one of each per layer");
  if (max_steps < 1) fail("max_steps " + std::to_string(max_steps) + ": expected >= 1");
  if (!(min_fraction >= 0 && min_fraction <= 1))
    fail("min_fraction " + format_number(min_fraction) + ": expected a fraction from 0 to 1");
  if (!(min_shift_nodes > 0) || !std::isfinite(min_shift_nodes))
    fail("min_shift_nodes " + format_number(min_shift_nodes) + ": expected > 0");
  if (dt.frames < 1 || !(dt.dt_s > 0) || !std::isfinite(dt.dt_s))
    fail("time step of " + std::to_string(dt.frames) + " frames, " + format_number(dt.dt_s) +
         " s: expected at least one frame");
  PreviousSteps p;
  double most = 0.0;  // the largest number of step shifts in dt
  for (std::size_t l = 0; l < speeds.size(); ++l) {
    if (!(speeds[l] >= 0) || !std::isfinite(speeds[l]))
      fail("layer " + std::to_string(l) + " speed " + format_number(speeds[l]) +
           " m/s: expected >= 0");
    if (!(dx[l] > 0) || !std::isfinite(dx[l]))
      fail("layer " + std::to_string(l) + " spacing " + format_number(dx[l]) + " m: expected > 0");
    if (!(fractions[l] >= 0) || !std::isfinite(fractions[l]))
      fail("layer " + std::to_string(l) + " fraction " + format_number(fractions[l]) +
           ": expected >= 0");
    if (fractions[l] < min_fraction) continue;
    const double shifts = speeds[l] * dt.dt_s / (min_shift_nodes * dx[l]);
    if (shifts >= 1.0 && shifts > most) {
      most = shifts;
      p.fastest_layer = int(l);
    }
  }
  const double cap = double(std::min(max_steps, dt.frames));
  p.steps = std::max(1, int(std::min(cap, std::floor(most + 1e-9))));
  return p;
}

WindError wind_error(double est_x, double est_y, double true_x, double true_y) {
  const double speed = std::hypot(true_x, true_y);
  const double ux = speed > 0 ? true_x / speed : 1.0, uy = speed > 0 ? true_y / speed : 0.0;
  const double ex = est_x - true_x, ey = est_y - true_y;
  return {ex * ux + ey * uy, -ex * uy + ey * ux};
}

LayerWindEstimator::LayerWindEstimator(const SystemGeometry& g,
                                       const std::vector<int>& delays_frames, double feed_rate_hz)
    : n_unknowns_(g.n_unknowns()) {
  const double rate = feed_rate_hz > 0 ? feed_rate_hz : g.frame_rate_hz();
  Direction centre;
  for (const Wfs& w : g.wfs()) {
    centre.x_rad += w.star.direction.x_rad / g.n_wfs();
    centre.y_rad += w.star.direction.y_rad / g.n_wfs();
  }
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[std::size_t(l)];
    const double h = g.layers()[std::size_t(l)].altitude_m;
    double cone = 1.0;
    for (const Wfs& w : g.wfs()) cone = std::min(cone, w.star.cone(h));
    const double width = g.telescope().diameter_m * cone;
    const int n = std::min({int(std::lround(width / grid.dx)) + 1, grid.nx, grid.ny});
    if (n < 4)
      throw std::invalid_argument("wind: layer " + std::to_string(l) + " at " + format_number(h) +
                                  " m: a window of " + std::to_string(n) +
                                  " nodes across the beam's footprint, expected at least 4");
    const auto start = [&](double c, double x0, int size) {
      return std::clamp(int(std::lround((c - 0.5 * width - x0) / grid.dx)), 0, size - n);
    };
    const int i0 = start(h * centre.x_rad, grid.x0, grid.nx);
    const int j0 = start(h * centre.y_rad, grid.y0, grid.ny);
    windows_.push_back({g.layer_offset(l) + Index(j0) * grid.nx + i0, grid.nx, n, grid.dx,
                        grid.x(i0), grid.y(j0)});
    velocity_.push_back(std::make_unique<PatternVelocity>(n, grid.dx, rate, delays_frames));
    buffer_.resize(std::max(buffer_.size(), std::size_t(n) * n));
  }
}

template <class T>
void LayerWindEstimator::add(const Vec<T>& x) {
  if (x.size() != n_unknowns_)
    throw std::invalid_argument("wind: layers of " + std::to_string(x.size()) +
                                " values: expected the geometry's " + std::to_string(n_unknowns_));
  for (std::size_t l = 0; l < windows_.size(); ++l) {
    const Window& w = windows_[l];
    for (int j = 0; j < w.n; ++j)
      for (int i = 0; i < w.n; ++i)
        buffer_[std::size_t(j) * w.n + i] = double(x[w.first + Index(j) * w.nx + i]);
    velocity_[l]->add(buffer_.data());
  }
}
template void LayerWindEstimator::add(const Vec<float>&);
template void LayerWindEstimator::add(const Vec<double>&);

std::vector<PatternVelocity::Estimate> LayerWindEstimator::estimate() const {
  std::vector<PatternVelocity::Estimate> e;
  for (const auto& v : velocity_) e.push_back(v->estimate());
  return e;
}

}  // namespace tomo::wind
