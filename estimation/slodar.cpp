#include "estimation/slodar.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include "core/config.hpp"
#include "core/turbulence.hpp"
#include "core/types.hpp"
#include "fft/fft_size.hpp"
#include "fft/fftw_plan.hpp"

namespace tomo::slodar {
namespace {

[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument("slodar: " + what); }

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool same_range(const GuideStar& a, const GuideStar& b) {
  if (!a.is_lgs() || !b.is_lgs()) return a.is_lgs() == b.is_lgs();
  return std::abs(a.range_m - b.range_m) <= 1e-9 * a.range_m;
}

// The altitude where offset k (subapertures) of a pair with baseline `theta` sees its layer:
// c(h) k d = h theta, c = 1 - h / H.
double altitude_of_offset(int k, double d, double theta, double range_m) {
  const double kd = k * d;
  return std::isfinite(range_m) ? kd / (theta + kd / range_m) : kd / theta;
}

}  // namespace

// One real P x P transform each way on its own buffers (FFTW_ESTIMATE, planned once).
struct Slodar::Fft {
  FftwBuffer<double> real;
  FftwBuffer<std::complex<double>> spectrum;
  FftwPlan2d<double> plan;
  explicit Fft(int p)
      : real(std::size_t(p) * p),
        spectrum(std::size_t(p) * (p / 2 + 1)),
        plan(p, p, 1, real.data(), spectrum.data(), 1) {}
};

// The von Karman OPD covariance at r0 = 1 m, tabulated against sqrt(r) (smooth where B(r) has
// its r^(5/3) cusp at 0) and interpolated linearly; and the fit's design.
struct Slodar::Theory {
  double r_max = 0.0, scale = 0.0;
  std::vector<double> table;
  Theory(double rmax, double outer_scale) : r_max(rmax) {
    constexpr int kPoints = 1 << 16;
    table.resize(kPoints + 1);
    scale = kPoints / std::sqrt(r_max);
    for (int i = 0; i <= kPoints; ++i) {
      const double s = double(i) / scale;
      table[std::size_t(i)] = von_karman_covariance(s * s, 1.0, outer_scale, 1.0);
    }
  }
  [[nodiscard]] double operator()(double x, double y) const {
    const double f = std::sqrt(std::sqrt(x * x + y * y)) * scale;
    const auto i = std::min(std::size_t(f), table.size() - 2);
    const double w = std::min(f - double(i), 1.0);
    return table[i] + w * (table[i + 1] - table[i]);
  }
  // The design: one row per (used pair, axis, offset) in the fit, one column per altitude,
  // each row weighted by sqrt(N); and where each row's datum is.
  struct Row {
    int used, axis, dx, dy;
    double weight;
  };
  std::vector<Row> rows;
  Eigen::MatrixXd a, normal;
};

Slodar::Slodar(const SystemGeometry& g, Options options) : o_(std::move(options)) {
  if (!(o_.max_altitude_m > 0) || !std::isfinite(o_.max_altitude_m))
    fail("max_altitude_m = " + format_number(o_.max_altitude_m) + ": expected a finite value > 0");
  if (!(o_.band_subapertures >= 0) || o_.band_subapertures > 1e3)
    fail("band_subapertures = " + format_number(o_.band_subapertures) + ": expected 0 to 1000");
  if (o_.min_pairs < 0) fail("min_pairs = " + std::to_string(o_.min_pairs) + ": expected >= 0");
  if (o_.edge_points < 1 || o_.edge_points > 64)
    fail("edge_points = " + std::to_string(o_.edge_points) + ": expected 1 to 64");
  for (std::size_t i = 0; i < o_.delays_frames.size(); ++i) {
    const int d = o_.delays_frames[i];
    if (d < 1 || d > 100'000 || (i > 0 && d <= o_.delays_frames[i - 1]))
      fail("delays_frames[" + std::to_string(i) + "] = " + std::to_string(d) +
           ": expected distinct delays of 1 to 100000 frames, ascending");
  }
  if (int(o_.altitudes_m.size()) > kMaxAltitudes)
    fail(std::to_string(o_.altitudes_m.size()) + " altitudes_m: expected at most " +
         std::to_string(kMaxAltitudes));
  if (const int i = first_bad_altitude(o_.altitudes_m); i >= 0)
    fail("altitudes_m[" + std::to_string(i) +
         "] = " + format_number(o_.altitudes_m[std::size_t(i)]) +
         ": expected finite altitudes >= 0, ascending");

  // The pairs: every two WFS, and each WFS with itself.
  const std::vector<Wfs>& wfs = g.wfs();
  int first = -1;  // the first WFS of the first usable cross pair: its grid is the common one
  for (int a = 0; a < g.n_wfs(); ++a)
    for (int b = a; b < g.n_wfs(); ++b) {
      Pair p;
      p.a = a;
      p.b = b;
      const Wfs &wa = wfs[std::size_t(a)], &wb = wfs[std::size_t(b)];
      const double tx = wb.star.direction.x_rad - wa.star.direction.x_rad;
      const double ty = wb.star.direction.y_rad - wa.star.direction.y_rad;
      p.baseline_rad = std::hypot(tx, ty);
      if (a == b && !o_.auto_covariances)
        p.why_not = "auto-covariances off";
      else if (wa.n_subap != wb.n_subap || wa.pitch_m != wb.pitch_m)
        p.why_not = "different subaperture grids";
      else if (!same_range(wa.star, wb.star))
        p.why_not = "different guide-star ranges (the footprints' scales differ)";
      else if (a != b && p.baseline_rad < 1e-12)
        p.why_not = "the same direction";
      else
        p.used = true;
      if (p.used && a != b) {
        p.resolution_m = altitude_of_offset(1, wa.pitch_m, p.baseline_rad, wa.star.range_m);
        p.max_altitude_m =
            altitude_of_offset(wa.n_subap - 1, wa.pitch_m, p.baseline_rad, wa.star.range_m);
        if (first < 0) first = a;
      }
      pairs_.push_back(p);
    }
  if (first < 0)
    fail("no pair of WFS in different directions with one guide-star range and one subaperture "
         "grid: expected at least one (the geometry " +
         g.name() + " has " + std::to_string(g.n_wfs()) + " WFS)");
  n_ = wfs[std::size_t(first)].n_subap;
  pitch_ = wfs[std::size_t(first)].pitch_m;
  for (Pair& p : pairs_)
    if (p.used && wfs[std::size_t(p.a)].n_subap != n_) {
      p.used = false;
      p.why_not = "a subaperture grid other than the first pair's";
    }
  if (o_.min_pairs == 0) o_.min_pairs = n_;

  // The altitudes.
  double theta_max = 0.0;
  if (o_.altitudes_m.empty()) {
    double step = kInfinity, top = 0.0;
    for (const Pair& p : pairs_)
      if (p.used && p.a != p.b) {
        step = std::min(step, p.resolution_m);
        top = std::max(top, p.max_altitude_m);
      }
    top = std::min(top, o_.max_altitude_m);
    const auto count = std::floor(top / step + 1e-9) + 1;
    if (count > kMaxAltitudes)
      fail("max_altitude_m = " + format_number(o_.max_altitude_m) + ": the automatic grid of " +
           format_number(step) + " m steps would have " + format_number(count) +
           " altitudes, expected at most " + std::to_string(kMaxAltitudes));
    for (int k = 0; k < int(count); ++k) altitudes_.push_back(k * step);
  } else {
    altitudes_ = o_.altitudes_m;
  }
  for (const Pair& p : pairs_)
    if (p.used) theta_max = std::max(theta_max, p.baseline_rad);

  // Per WFS: its slopes and valid subapertures.
  std::vector<bool> needed(std::size_t(g.n_wfs()), false);
  for (const Pair& p : pairs_)
    if (p.used) needed[std::size_t(p.a)] = needed[std::size_t(p.b)] = true;
  n_slopes_ = g.n_slopes();
  for (const Wfs& w : wfs) {
    directions_.push_back(w.star.direction);
    ranges_.push_back(w.star.range_m);
  }
  offset_.resize(std::size_t(g.n_wfs()));
  valid_.resize(std::size_t(g.n_wfs()));
  for (int w = 0; w < g.n_wfs(); ++w) {
    offset_[std::size_t(w)] = g.wfs_slope_offset(w);
    valid_[std::size_t(w)] = wfs[std::size_t(w)].valid_index;
    if (needed[std::size_t(w)]) wfs_of_.push_back(w);
  }

  pad_ = fft_friendly_size(2 * n_ - 1, 8);
  fft_ = std::make_unique<Fft>(pad_);
  const std::size_t p2 = std::size_t(pad_) * pad_, m = std::size_t(pad_) * (pad_ / 2 + 1);
  n_wfs_ = g.n_wfs();
  slots_ = o_.delays_frames.empty() ? 1 : o_.delays_frames.back() + 1;
  const int lags = 1 + int(o_.delays_frames.size());
  spectrum_.assign(std::size_t(slots_) * std::size_t(n_wfs_) * 2, {});
  sum_.assign(std::size_t(n_wfs_) * 2, {});
  for (int w : wfs_of_)
    for (int axis = 0; axis < 2; ++axis) {
      for (int slot = 0; slot < slots_; ++slot)
        spectrum_[std::size_t((slot * n_wfs_ + w) * 2 + axis)].assign(m, {});
      sum_[std::size_t(2 * w + axis)].assign(p2, 0.0);
    }
  lag_pairs_.assign(std::size_t(lags), 0);

  // N(delta) per used pair, from the masks' cross-correlation.
  auto correlate = [&](const std::vector<double>& ma, const std::vector<double>& mb) {
    std::copy(ma.begin(), ma.end(), fft_->real.data());
    fft_->plan.forward();
    std::vector<std::complex<double>> fa(fft_->spectrum.data(), fft_->spectrum.data() + m);
    std::copy(mb.begin(), mb.end(), fft_->real.data());
    fft_->plan.forward();
    for (std::size_t k = 0; k < m; ++k) fft_->spectrum.data()[k] *= std::conj(fa[k]);
    fft_->plan.inverse();
    std::vector<double> c(fft_->real.data(), fft_->real.data() + p2);
    for (double& v : c) v /= double(p2);
    return c;
  };
  auto mask = [&](int w) {
    std::vector<double> mk(p2, 0.0);
    for (int v : valid_[std::size_t(w)]) mk[std::size_t(v / n_) * pad_ + std::size_t(v % n_)] = 1;
    return mk;
  };
  for (const Pair& p : pairs_) {
    if (!p.used) continue;
    counts_.push_back(correlate(mask(p.a), mask(p.b)));
    for (double& v : counts_.back()) v = std::round(v);
    for (int k = 0; k < 2 * lags; ++k) cross_.emplace_back(m);
  }

  // The theory's table, far enough for every separation of the fit.
  table_top_m_ = std::max(altitudes_.back(), o_.max_altitude_m);
  const double r_max = std::sqrt(2.0) * (n_ + 1) * pitch_ + table_top_m_ * theta_max + 1.0;
  theory_ = std::make_unique<Theory>(1.01 * r_max, g.outer_scale_m());

  // The rows of the fit.
  int used = 0;
  for (Pair& p : pairs_) {
    if (!p.used) continue;
    const std::vector<double>& cnt = counts_[std::size_t(used)];
    const Wfs &wa = wfs[std::size_t(p.a)], &wb = wfs[std::size_t(p.b)];
    const double ux = -(wb.star.direction.x_rad - wa.star.direction.x_rad) / p.baseline_rad;
    const double uy = -(wb.star.direction.y_rad - wa.star.direction.y_rad) / p.baseline_rad;
    for (int dy = -(n_ - 1); dy <= n_ - 1; ++dy)
      for (int dx = -(n_ - 1); dx <= n_ - 1; ++dx) {
        const double nd =
            cnt[std::size_t((dy + pad_) % pad_) * pad_ + std::size_t((dx + pad_) % pad_)];
        if (nd < o_.min_pairs || nd < 1) continue;
        const bool in = p.a == p.b
                            ? (std::abs(dx) <= 2 && std::abs(dy) <= 2 && (dx != 0 || dy != 0))
                            : std::abs(-dx * uy + dy * ux) <= o_.band_subapertures + 1e-9;
        if (!in) continue;
        ++p.offsets;
        for (int axis = 0; axis < 2; ++axis)
          theory_->rows.push_back({used, axis, dx, dy, std::sqrt(nd)});
      }
    ++used;
  }
  if (theory_->rows.empty())
    fail("min_pairs = " + std::to_string(o_.min_pairs) +
         ": no offset of any pair has that many subaperture pairs");
  theory_->a = design(altitudes_);
  theory_->normal = theory_->a.transpose() * theory_->a;
}

Eigen::MatrixXd Slodar::design(const std::vector<double>& altitudes) const {
  Eigen::MatrixXd a(Index(theory_->rows.size()), Index(altitudes.size()));
  std::vector<int> used_pair;
  for (int i = 0; i < int(pairs_.size()); ++i)
    if (pairs_[std::size_t(i)].used) used_pair.push_back(i);
  for (Index r = 0; r < a.rows(); ++r) {
    const Theory::Row& row = theory_->rows[std::size_t(r)];
    for (Index c = 0; c < a.cols(); ++c)
      a(r, c) = row.weight * response(used_pair[std::size_t(row.used)], row.axis, row.dx, row.dy,
                                      altitudes[std::size_t(c)]);
  }
  return a;
}

Slodar::~Slodar() = default;

int Slodar::used_index(int p) const {
  if (p < 0 || p >= int(pairs_.size()) || !pairs_[std::size_t(p)].used)
    throw std::out_of_range("slodar: pair " + std::to_string(p) + " is not a used pair");
  int u = 0;
  for (int i = 0; i < p; ++i) u += pairs_[std::size_t(i)].used ? 1 : 0;
  return u;
}

double Slodar::response(int p, int axis, int dx, int dy, double h) const {
  return response(p, axis, double(dx), double(dy), h);
}

double Slodar::response(int p, int axis, double dx, double dy, double h) const {
  const Pair& pair = pairs_.at(std::size_t(p));
  (void)used_index(p);
  const double d = pitch_;
  // Both WFS of a used pair have one range, so one cone factor c; the subapertures' centres
  // lie R = c delta d + h (theta_B - theta_A) apart on the layer.
  const Direction &ta = directions_[std::size_t(pair.a)], &tb = directions_[std::size_t(pair.b)];
  const double c = cone(p, h);
  const double rx = c * dx * d + h * (tb.x_rad - ta.x_rad);
  const double ry = c * dy * d + h * (tb.y_rad - ta.y_rad);
  const int q = o_.edge_points;
  const double half = 0.5 * c * d;
  double sum = 0.0;
  for (int k = 0; k <= q; ++k) {
    const double tk = (k == 0 || k == q) ? 0.5 / q : 1.0 / q;
    const double ek = c * d * (double(k) / q - 0.5);
    for (int l = 0; l <= q; ++l) {
      const double tl = (l == 0 || l == q) ? 0.5 / q : 1.0 / q;
      const double el = c * d * (double(l) / q - 0.5);
      // Edge points: (+-c d / 2, e) for x slopes, (e, +-c d / 2) for y slopes; the sign of a
      // term is the product of the two edges' signs.
      double b = 0.0;
      for (int sk = -1; sk <= 1; sk += 2)
        for (int sl = -1; sl <= 1; sl += 2) {
          const double ax = axis == 0 ? sk * half : ek, ay = axis == 0 ? ek : sk * half;
          const double bx = axis == 0 ? sl * half : el, by = axis == 0 ? el : sl * half;
          b += sk * sl * (*theory_)(rx + bx - ax, ry + by - ay);
        }
      sum += tk * tl * b;
    }
  }
  return sum / (d * d);
}

void Slodar::add(const Eigen::Ref<const Eigen::VectorXd>& s) {
  if (s.size() != n_slopes_)
    fail("a frame of " + std::to_string(s.size()) + " slopes: expected the geometry's " +
         std::to_string(n_slopes_));
  if (!s.allFinite()) {
    Index i = 0;
    while (std::isfinite(s[i])) ++i;
    fail("slope " + std::to_string(i) + " = " + format_number(s[i]) +
         ": expected finite slopes (the frame is not counted)");
  }
  const std::size_t p2 = std::size_t(pad_) * pad_, m = std::size_t(pad_) * (pad_ / 2 + 1);
  const int slot = int(frames_ % slots_);
  for (int w : wfs_of_) {
    const std::vector<int>& valid = valid_[std::size_t(w)];
    const Index nv = Index(valid.size());
    for (int axis = 0; axis < 2; ++axis) {
      double* real = fft_->real.data();
      std::fill(real, real + p2, 0.0);
      std::vector<double>& sum = sum_[std::size_t(2 * w + axis)];
      for (Index k = 0; k < nv; ++k) {
        const int v = valid[std::size_t(k)];
        const std::size_t at = std::size_t(v / n_) * pad_ + std::size_t(v % n_);
        const double x = s[offset_[std::size_t(w)] + axis * nv + k];
        real[at] = x;
        sum[at] += x;
      }
      fft_->plan.forward();
      std::copy(fft_->spectrum.data(), fft_->spectrum.data() + m,
                spectrum_[std::size_t((slot * n_wfs_ + w) * 2 + axis)].begin());
    }
  }
  // cross += conj(F_A(t - tau)) F_B(t), in real arithmetic, for each lag that has a past frame.
  const int lags = int(lag_pairs_.size());
  for (int lag = 0; lag < lags; ++lag) {
    const long tau = lag == 0 ? 0 : o_.delays_frames[std::size_t(lag - 1)];
    if (frames_ - sequence_start_ < tau) continue;
    const int past = int((frames_ - tau) % slots_);
    int u = 0;
    for (const Pair& p : pairs_) {
      if (!p.used) continue;
      for (int axis = 0; axis < 2; ++axis) {
        const double* fa = reinterpret_cast<const double*>(
            spectrum_[std::size_t((past * n_wfs_ + p.a) * 2 + axis)].data());
        const double* fb = reinterpret_cast<const double*>(
            spectrum_[std::size_t((slot * n_wfs_ + p.b) * 2 + axis)].data());
        double* c =
            reinterpret_cast<double*>(cross_[std::size_t((u * lags + lag) * 2 + axis)].data());
        for (std::size_t k = 0; k < 2 * m; k += 2) {
          c[k] += fa[k] * fb[k] + fa[k + 1] * fb[k + 1];
          c[k + 1] += fa[k] * fb[k + 1] - fa[k + 1] * fb[k];
        }
      }
      ++u;
    }
    ++lag_pairs_[std::size_t(lag)];
  }
  ++frames_;
}

void Slodar::compute_covariances() const {
  if (covariance_frames_ == frames_) return;
  const std::size_t p2 = std::size_t(pad_) * pad_, m = std::size_t(pad_) * (pad_ / 2 + 1);
  const double t = double(frames_);
  // The spectra of the time-mean maps.
  std::vector<std::vector<std::complex<double>>> mean(sum_.size());
  for (int w : wfs_of_)
    for (int axis = 0; axis < 2; ++axis) {
      const std::vector<double>& sum = sum_[std::size_t(2 * w + axis)];
      for (std::size_t k = 0; k < p2; ++k) fft_->real.data()[k] = sum[k] / t;
      fft_->plan.forward();
      mean[std::size_t(2 * w + axis)].assign(fft_->spectrum.data(), fft_->spectrum.data() + m);
    }
  covariance_.assign(cross_.size(), {});
  const int lags = int(lag_pairs_.size());
  int u = 0;
  for (const Pair& p : pairs_) {
    if (!p.used) continue;
    for (int lag = 0; lag < lags; ++lag)
      for (int axis = 0; axis < 2; ++axis) {
        const std::size_t at = std::size_t((u * lags + lag) * 2 + axis);
        const long pairs = lag_pairs_[std::size_t(lag)];
        if (pairs == 0) continue;
        const auto& cross = cross_[at];
        const auto& ma = mean[std::size_t(2 * p.a + axis)];
        const auto& mb = mean[std::size_t(2 * p.b + axis)];
        for (std::size_t k = 0; k < m; ++k)
          fft_->spectrum.data()[k] =
              cross[k] / double(pairs) -
              (o_.remove_mean ? std::conj(ma[k]) * mb[k] : std::complex<double>());
        fft_->plan.inverse();
        std::vector<double>& c = covariance_[at];
        c.assign(p2, 0.0);
        const std::vector<double>& cnt = counts_[std::size_t(u)];
        for (std::size_t k = 0; k < p2; ++k)
          c[k] = cnt[k] > 0 ? fft_->real.data()[k] / (double(p2) * cnt[k]) : 0.0;
      }
    ++u;
  }
  covariance_frames_ = frames_;
}

double Slodar::measured(int p, int axis, int dx, int dy, int lag) const {
  const int u = used_index(p);
  const int lags = int(lag_pairs_.size());
  if (axis < 0 || axis > 1 || std::abs(dx) >= n_ || std::abs(dy) >= n_ || lag < 0 || lag >= lags)
    throw std::out_of_range("slodar: axis " + std::to_string(axis) + ", offset (" +
                            std::to_string(dx) + ", " + std::to_string(dy) + "), lag " +
                            std::to_string(lag));
  if (frames_ < 2) throw std::logic_error("slodar: fewer than 2 frames");
  if (lag_pairs_[std::size_t(lag)] == 0)
    throw std::logic_error("slodar: no frame pair " + std::to_string(lag) + " delays apart yet");
  compute_covariances();
  return covariance_[std::size_t((u * lags + lag) * 2 + axis)]
                    [std::size_t((dy + pad_) % pad_) * pad_ + std::size_t((dx + pad_) % pad_)];
}

double Slodar::cone(int p, double h) const {
  const double range = ranges_[std::size_t(pairs_.at(std::size_t(p)).a)];
  return std::isfinite(range) ? 1.0 - h / range : 1.0;
}

std::pair<double, double> Slodar::offset_of(int p, double h) const {
  const Pair& pair = pairs_.at(std::size_t(p));
  const Direction &ta = directions_[std::size_t(pair.a)], &tb = directions_[std::size_t(pair.b)];
  const double cd = cone(p, h) * pitch_;
  return {-h * (tb.x_rad - ta.x_rad) / cd, -h * (tb.y_rad - ta.y_rad) / cd};
}

long Slodar::count(int p, int dx, int dy) const {
  const int u = used_index(p);
  if (std::abs(dx) >= n_ || std::abs(dy) >= n_) return 0;
  return long(counts_[std::size_t(u)]
                     [std::size_t((dy + pad_) % pad_) * pad_ + std::size_t((dx + pad_) % pad_)]);
}

Profile Slodar::estimate() const { return fit(altitudes_, theory_->a, theory_->normal); }

Profile Slodar::estimate(const std::vector<double>& altitudes) const {
  if (altitudes.empty() || int(altitudes.size()) > kMaxAltitudes)
    fail(std::to_string(altitudes.size()) + " altitudes: expected 1 to " +
         std::to_string(kMaxAltitudes));
  for (std::size_t i = 0; i < altitudes.size(); ++i) {
    const double h = altitudes[i];
    if (!(h >= 0) || h > table_top_m_ + 1e-6)
      fail("altitude " + std::to_string(i) + " = " + format_number(h) + " m: expected 0 to " +
           format_number(table_top_m_) + " m (max_altitude_m, or the fit's highest altitude)");
  }
  const Eigen::MatrixXd a = design(altitudes);
  return fit(altitudes, a, a.transpose() * a);
}

Profile Slodar::fit(const std::vector<double>& altitudes, const Eigen::MatrixXd& a,
                    const Eigen::MatrixXd& normal) const {
  if (frames_ < 2) throw std::logic_error("slodar: fewer than 2 frames");
  compute_covariances();
  Eigen::VectorXd y(a.rows());
  for (Index r = 0; r < a.rows(); ++r) {
    const Theory::Row& row = theory_->rows[std::size_t(r)];
    const std::size_t at = std::size_t((row.used * int(lag_pairs_.size())) * 2 + row.axis);
    y[r] = row.weight * covariance_[at][std::size_t((row.dy + pad_) % pad_) * pad_ +
                                        std::size_t((row.dx + pad_) % pad_)];
  }
  const Eigen::VectorXd v = a.transpose() * y;
  const Eigen::VectorXd x = nnls(normal, v);
  const double total = x.sum();
  if (!(total > 0))
    throw std::domain_error("slodar: the fit found no turbulence in " + std::to_string(frames_) +
                            " frames (all covariances explained by none of the altitudes)");
  Profile p;
  p.altitude_m = altitudes;
  p.frames = frames_;
  p.pairs = pairs_;
  p.r0_m = std::pow(total, -3.0 / 5.0);
  const double k = 2.0 * kPi / kR0Wavelength;
  for (Index i = 0; i < x.size(); ++i) {
    p.fraction.push_back(x[i] / total);
    p.cn2_dh_m13.push_back(x[i] / (0.423 * k * k));
  }
  p.relative_residual = (a * x - y).norm() / y.norm();
  return p;
}

Eigen::VectorXd nnls(const Eigen::MatrixXd& m_in, const Eigen::VectorXd& v_in) {
  const Index n = v_in.size();
  if (m_in.rows() != n || m_in.cols() != n)
    throw std::invalid_argument("nnls: the normal matrix is not " + std::to_string(n) + " x " +
                                std::to_string(n));
  // Scaled to a unit diagonal (the altitudes' responses differ by orders of magnitude);
  // a column without any response stays at 0.
  Eigen::VectorXd s(n);
  for (Index i = 0; i < n; ++i) s[i] = m_in(i, i) > 0 ? 1.0 / std::sqrt(m_in(i, i)) : 0.0;
  const Eigen::MatrixXd m = s.asDiagonal() * m_in * s.asDiagonal();
  const Eigen::VectorXd v = s.asDiagonal() * v_in;
  // Relative to the data: covariances of slopes are of order 1e-13 rad^2.
  const double tol = 1e-12 * v.cwiseAbs().maxCoeff();
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  std::vector<bool> passive(std::size_t(n), false);
  auto solve_passive = [&] {
    std::vector<Index> idx;
    for (Index i = 0; i < n; ++i)
      if (passive[std::size_t(i)]) idx.push_back(i);
    const Index k = Index(idx.size());
    Eigen::MatrixXd mp(k, k);
    Eigen::VectorXd vp(k);
    for (Index i = 0; i < k; ++i) {
      vp[i] = v[idx[std::size_t(i)]];
      for (Index j = 0; j < k; ++j) mp(i, j) = m(idx[std::size_t(i)], idx[std::size_t(j)]);
      mp(i, i) += 1e-12;  // near-collinear responses of neighbouring altitudes
    }
    const Eigen::VectorXd zp = mp.ldlt().solve(vp);
    Eigen::VectorXd z = Eigen::VectorXd::Zero(n);
    for (Index i = 0; i < k; ++i) z[idx[std::size_t(i)]] = zp[i];
    return z;
  };
  for (Index outer = 0; outer < 3 * n + 10; ++outer) {
    const Eigen::VectorXd w = v - m * x;
    Index best = -1;
    for (Index i = 0; i < n; ++i)
      if (!passive[std::size_t(i)] && s[i] > 0 && w[i] > tol && (best < 0 || w[i] > w[best]))
        best = i;
    if (best < 0) break;
    passive[std::size_t(best)] = true;
    for (Index inner = 0; inner < 3 * n + 10; ++inner) {
      const Eigen::VectorXd z = solve_passive();
      bool feasible = true;
      double alpha = 1.0;
      for (Index i = 0; i < n; ++i)
        if (passive[std::size_t(i)] && z[i] <= 0) {
          feasible = false;
          alpha = std::min(alpha, x[i] / (x[i] - z[i]));
        }
      if (feasible) {
        x = z;
        break;
      }
      x += alpha * (z - x);
      for (Index i = 0; i < n; ++i)
        if (passive[std::size_t(i)] && x[i] <= tol * 1e-3) {
          passive[std::size_t(i)] = false;
          x[i] = 0.0;
        }
    }
  }
  return s.asDiagonal() * x;
}

std::vector<CrossCorrelationWind> cross_correlation_winds(const Slodar& s,
                                                          const std::vector<double>& altitudes,
                                                          double feed_rate_hz,
                                                          double max_speed_ms) {
  const std::vector<int>& delays = s.delays_frames();
  if (delays.empty()) throw std::logic_error("slodar: winds need delays (Options::delays_frames)");
  if (!(feed_rate_hz > 0) || !std::isfinite(feed_rate_hz))
    fail("feed_rate_hz = " + format_number(feed_rate_hz) + ": expected a finite rate > 0");
  if (!(max_speed_ms > 0) || !std::isfinite(max_speed_ms))
    fail("max_speed_ms = " + format_number(max_speed_ms) + ": expected a finite speed > 0");
  if (s.frames() <= delays.back())
    throw std::logic_error("slodar: " + std::to_string(s.frames()) +
                           " frames: the longest delay needs more");
  const int n = s.n_subapertures(), side = 2 * n - 1, half = n / 2;
  // Per cross pair and lag: the x + y covariance map, 0 where too few subaperture pairs.
  std::vector<int> cross;
  for (int p = 0; p < int(s.pairs().size()); ++p)
    if (s.pairs()[std::size_t(p)].used &&
        s.pairs()[std::size_t(p)].a != s.pairs()[std::size_t(p)].b)
      cross.push_back(p);
  const int lags = int(delays.size());
  std::vector<std::vector<double>> maps(cross.size() * std::size_t(lags));
  for (std::size_t c = 0; c < cross.size(); ++c)
    for (int lag = 1; lag <= lags; ++lag) {
      std::vector<double>& m = maps[c * std::size_t(lags) + std::size_t(lag - 1)];
      m.assign(std::size_t(side) * side, 0.0);
      for (int dy = -(n - 1); dy <= n - 1; ++dy)
        for (int dx = -(n - 1); dx <= n - 1; ++dx)
          m[std::size_t(dy + n - 1) * side + std::size_t(dx + n - 1)] =
              s.count(cross[c], dx, dy) >= n
                  ? s.measured(cross[c], 0, dx, dy, lag) + s.measured(cross[c], 1, dx, dy, lag)
                  : kNaN;
    }
  // The map at a continuous offset, bilinearly; NaN where its four nodes are not all measured.
  auto sample = [&](const std::vector<double>& m, double x, double y) {
    const double fx = x + (n - 1), fy = y + (n - 1);
    if (!(fx >= 0 && fy >= 0 && fx <= side - 1 && fy <= side - 1)) return kNaN;
    const int i = std::min(int(fx), side - 2), j = std::min(int(fy), side - 2);
    const double u = fx - i, v = fy - j;
    auto at = [&](int a, int b) { return m[std::size_t(b) * side + std::size_t(a)]; };
    return (1 - u) * (1 - v) * at(i, j) + u * (1 - v) * at(i + 1, j) + (1 - u) * v * at(i, j + 1) +
           u * v * at(i + 1, j + 1);
  };
  // The other layers' peaks, modelled: each layer's impulse response with its fitted
  // strength (the profile at `altitudes`), displaced by its current wind estimate, is taken
  // out of the maps before a layer's own peak is tracked; three rounds over the layers, the
  // first with the others' peaks where they start (zero delay).
  const Profile strength = s.estimate(altitudes);
  const double k2 = 0.423 * std::pow(2.0 * kPi / kR0Wavelength, 2);
  const std::size_t nl = altitudes.size();
  std::vector<CrossCorrelationWind> out(nl);
  // Per layer, lag and cross pair: the layer's modelled map at its current displacement
  // (empty before its first estimate: then at zero delay's place).
  std::vector<std::vector<double>> modelled(nl * std::size_t(lags) * cross.size());
  auto model_of = [&](std::size_t l, int lag, std::size_t c) -> const std::vector<double>& {
    std::vector<double>& m =
        modelled[(l * std::size_t(lags) + std::size_t(lag - 1)) * cross.size() + c];
    if (!m.empty()) return m;
    m.assign(std::size_t(side) * side, 0.0);
    const double tau = delays[std::size_t(lag - 1)] / feed_rate_hz;
    const double x = strength.cn2_dh_m13[l] * k2;
    if (!(x > 0)) return m;
    const double cd = s.cone(cross[c], altitudes[l]) * s.pitch_m();
    const double sx = out[l].vx_ms * tau / cd, sy = out[l].vy_ms * tau / cd;
    const std::vector<double>& data = maps[c * std::size_t(lags) + std::size_t(lag - 1)];
    for (int dy = -(n - 1); dy <= n - 1; ++dy)
      for (int dx = -(n - 1); dx <= n - 1; ++dx) {
        const std::size_t at = std::size_t(dy + n - 1) * side + std::size_t(dx + n - 1);
        if (std::isnan(data[at])) continue;
        m[at] = x * (s.response(cross[c], 0, dx - sx, dy - sy, altitudes[l]) +
                     s.response(cross[c], 1, dx - sx, dy - sy, altitudes[l]));
      }
    return m;
  };
  std::vector<std::size_t> order(nl);
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::sort(order.begin(), order.end(),
            [&](auto a, auto b) { return strength.fraction[a] > strength.fraction[b]; });
  for (int round = 0; round < 3; ++round)
    for (std::size_t l : order) {
      const double h = altitudes[l];
      CrossCorrelationWind w;
      w.altitude_m = h;
      std::vector<std::pair<double, double>> start;
      for (int p : cross) start.push_back(s.offset_of(p, h));
      const double cd = s.cone(cross.front(), h) * s.pitch_m();
      double track_x = 0, track_y = 0;
      std::vector<bool> inside;
      for (int lag = 1; lag <= lags; ++lag) {
        // This delay's maps less the other layers' modelled peaks.
        std::vector<std::vector<double>> residual(cross.size());
        for (std::size_t c = 0; c < cross.size(); ++c)
          residual[c] = maps[c * std::size_t(lags) + std::size_t(lag - 1)];
        for (std::size_t k = 0; k < nl; ++k) {
          if (k == l) continue;
          for (std::size_t c = 0; c < cross.size(); ++c) {
            const std::vector<double>& m = model_of(k, lag, c);
            for (std::size_t i = 0; i < m.size(); ++i) residual[c][i] -= m[i];
          }
        }
        // The sum over the pairs (0 from a pair that does not measure the map there: a high
        // layer's peak leaves the maps of some pairs as it moves).
        auto score = [&](double x, double y) {
          double sum = 0.0;
          for (std::size_t c = 0; c < cross.size(); ++c) {
            const double v = sample(residual[c], start[c].first + x, start[c].second + y);
            if (!std::isnan(v)) sum += v;
          }
          return sum;
        };
        // Tracked: the first delay's peak within the displacement of the fastest wind, each
        // next one near the last one's displacement scaled to its delay.
        const double tau = delays[std::size_t(lag - 1)];
        double cx = 0, cy = 0, radius = max_speed_ms * tau / feed_rate_hz / cd + 1.0;
        if (lag > 1) {
          const double scale = tau / delays[std::size_t(lag - 2)];
          cx = track_x * scale;
          cy = track_y * scale;
          radius = 1.0 + 0.25 * std::hypot(cx, cy);
        }
        int bx = int(std::lround(cx)), by = int(std::lround(cy));
        double best = -kInfinity;
        for (int y = -half; y <= half; ++y)
          for (int x = -half; x <= half; ++x) {
            if (std::hypot(x - cx, y - cy) > radius) continue;
            if (const double v = score(x, y); v > best) best = v, bx = x, by = y;
          }
        best = score(bx, by);
        auto refine = [&](double a, double b, double f) {
          const double curvature = a - 2 * b + f;
          return curvature < 0 ? std::clamp(0.5 * (a - f) / curvature, -0.5, 0.5) : 0.0;
        };
        const double px = bx + refine(score(bx - 1, by), best, score(bx + 1, by));
        const double py = by + refine(score(bx, by - 1), best, score(bx, by + 1));
        track_x = px;
        track_y = py;
        const bool in = std::abs(bx) < half && std::abs(by) < half;
        inside.push_back(in);
        w.shift_x_m.push_back(px * cd);
        w.shift_y_m.push_back(py * cd);
        w.used.push_back(in && std::hypot(px, py) >= kMinShiftSubapertures);
      }
      w.reliable = std::find(w.used.begin(), w.used.end(), true) != w.used.end();
      if (!w.reliable) {
        const auto last = std::find(inside.rbegin(), inside.rend(), true);
        w.used[last != inside.rend() ? std::size_t(inside.rend() - last) - 1 : 0] = true;
      }
      double stt = 0, stx = 0, sty = 0;
      for (int k = 0; k < lags; ++k) {
        if (!w.used[std::size_t(k)]) continue;
        const double tau = delays[std::size_t(k)] / feed_rate_hz;
        stt += tau * tau;
        stx += tau * w.shift_x_m[std::size_t(k)];
        sty += tau * w.shift_y_m[std::size_t(k)];
      }
      w.vx_ms = stx / stt;
      w.vy_ms = sty / stt;
      out[l] = w;
      for (int lag = 1; lag <= lags; ++lag)  // its model moves with the new estimate
        for (std::size_t c = 0; c < cross.size(); ++c)
          modelled[(l * std::size_t(lags) + std::size_t(lag - 1)) * cross.size() + c].clear();
    }
  return out;
}

int first_bad_altitude(const std::vector<double>& h) {
  for (std::size_t i = 0; i < h.size(); ++i)
    if (!(h[i] >= 0) || !std::isfinite(h[i]) || (i > 0 && !(h[i] > h[i - 1]))) return int(i);
  return -1;
}

std::vector<double> map_to_layers(const std::vector<double>& altitudes,
                                  const std::vector<double>& fractions,
                                  const std::vector<double>& layers) {
  if (altitudes.size() != fractions.size())
    fail(std::to_string(fractions.size()) + " fractions for " + std::to_string(altitudes.size()) +
         " altitudes: expected one per altitude");
  if (layers.empty()) fail("no layer altitudes: expected at least one");
  std::vector<std::size_t> order(layers.size());
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::sort(order.begin(), order.end(), [&](auto i, auto j) { return layers[i] < layers[j]; });
  std::vector<double> out(layers.size(), 0.0);
  for (std::size_t i = 0; i < altitudes.size(); ++i) {
    const double h = altitudes[i], f = fractions[i];
    if (h <= layers[order.front()]) {
      out[order.front()] += f;
      continue;
    }
    if (h >= layers[order.back()]) {
      out[order.back()] += f;
      continue;
    }
    std::size_t k = 0;
    while (layers[order[k + 1]] < h) ++k;
    const double lo = layers[order[k]], hi = layers[order[k + 1]];
    const double w = hi > lo ? (h - lo) / (hi - lo) : 0.0;
    out[order[k]] += (1.0 - w) * f;
    out[order[k + 1]] += w * f;
  }
  const double total = std::accumulate(out.begin(), out.end(), 0.0);
  if (total > 0)
    for (double& v : out) v /= total;
  return out;
}

}  // namespace tomo::slodar
