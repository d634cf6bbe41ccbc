#include "tools/moao/moao.hpp"

#include <omp.h>

#include <chrono>
#include <cmath>
#include <complex>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "engine/reconstructor.hpp"
#include "fft/fftw_plan.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"

namespace tomo::moao {

FinePupil::FinePupil(const Telescope& telescope, const Grid& nodes, int sampling) : nodes_(nodes) {
  if (sampling < 1)
    throw std::invalid_argument("moao: fine sampling " + std::to_string(sampling) +
                                ": expected >= 1");
  if (nodes.nx < 2 || nodes.ny < 2)
    throw std::invalid_argument("moao: DM of " + std::to_string(nodes.nx) + " x " +
                                std::to_string(nodes.ny) + " actuators: expected 2 x 2 or more");
  fine_.dx = nodes.dx / sampling;
  fine_.x0 = nodes.x0;
  fine_.y0 = nodes.y0;
  fine_.nx = (nodes.nx - 1) * sampling + 1;
  fine_.ny = (nodes.ny - 1) * sampling + 1;
  const double r_out = 0.5 * telescope.diameter_m, r_in = 0.5 * telescope.obstruction_m;
  for (int j = 0; j < fine_.ny; ++j)
    for (int i = 0; i < fine_.nx; ++i) {
      const double r = std::hypot(fine_.x(i), fine_.y(j));
      if (r > r_out || r < r_in) continue;
      // The cell of fine point (i, j): nodes (ci, cj) to (ci + 1, cj + 1); the last row and
      // column of points sit on the far edge of the last cell (weight 1).
      const int ci = std::min(i / sampling, nodes.nx - 2),
                cj = std::min(j / sampling, nodes.ny - 2);
      points_.push_back({Index(j) * fine_.nx + i, Index(cj) * nodes.nx + ci,
                         double(i - ci * sampling) / sampling,
                         double(j - cj * sampling) / sampling});
    }
  if (points_.empty()) throw std::invalid_argument("moao: no fine point inside the pupil");
}

template <class V>
void FinePupil::residual(const Eigen::VectorXd& truth, const V& dm, Eigen::VectorXd& out) const {
  if (truth.size() != fine_.size() || dm.size() != nodes_.size())
    throw std::invalid_argument("moao: wrong truth or DM vector size");
  out.resize(n_points());
  const Index nx = nodes_.nx;
  for (Index p = 0; p < n_points(); ++p) {
    const Point& q = points_[std::size_t(p)];
    const double a = double(dm[q.node]), b = double(dm[q.node + 1]);
    const double c = double(dm[q.node + nx]), d = double(dm[q.node + nx + 1]);
    const double shape =
        (1 - q.wy) * ((1 - q.wx) * a + q.wx * b) + q.wy * ((1 - q.wx) * c + q.wx * d);
    out[p] = truth[q.fine] - shape;
  }
}
template void FinePupil::residual(const Eigen::VectorXd&, const Vec<float>&,
                                  Eigen::VectorXd&) const;
template void FinePupil::residual(const Eigen::VectorXd&, const Vec<double>&,
                                  Eigen::VectorXd&) const;

double strehl(const Eigen::VectorXd& residual_m, double wavelength_m) {
  const double k = 2 * kPi / wavelength_m;
  double re = 0, im = 0;
  for (Index i = 0; i < residual_m.size(); ++i) {
    re += std::cos(k * residual_m[i]);
    im += std::sin(k * residual_m[i]);
  }
  const double n = double(residual_m.size());
  return (re * re + im * im) / (n * n);
}

double rms_nm(const Eigen::VectorXd& residual_m) {
  const double mean = residual_m.mean();
  return std::sqrt((residual_m.array() - mean).square().mean()) * 1e9;
}

std::vector<Layer> wind_with_error(std::vector<Layer> layers, double parallel,
                                   double perpendicular) {
  for (Layer& l : layers) {
    const double speed = std::hypot(l.wind_x_ms, l.wind_y_ms);
    const double ux = speed > 0 ? l.wind_x_ms / speed : 1.0,
                 uy = speed > 0 ? l.wind_y_ms / speed : 0.0;
    l.wind_x_ms += parallel * ux - perpendicular * uy;
    l.wind_y_ms += parallel * uy + perpendicular * ux;
  }
  return layers;
}

namespace {

void check(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("moao: " + what);
}

// Long-exposure PSFs: per thread a complex buffer of the zero-padded fine pupil and one
// FFTW plan executed on each thread's buffer (FFTW's new-array execute is thread-safe).
class PsfAccumulator {
 public:
  PsfAccumulator(const FinePupil& pupil, int n_dir, int threads)
      : pupil_(pupil),
        nx_(2 * pupil.grid().nx),
        ny_(2 * pupil.grid().ny),
        sums_(std::size_t(n_dir)) {
    for (int t = 0; t < threads; ++t) buffers_.emplace_back(std::size_t(nx_) * ny_);
    for (auto& s : sums_) s.fill(Eigen::ArrayXXd::Zero(nx_, ny_));
    const auto lock = lock_fftw_planner();
    auto* b = reinterpret_cast<fftw_complex*>(buffers_[0].data());  // planned on thread 0's
    plan_ = fftw_plan_dft_2d(ny_, nx_, b, b, FFTW_FORWARD, FFTW_ESTIMATE);
  }
  ~PsfAccumulator() {
    const auto lock = lock_fftw_planner();
    fftw_destroy_plan(plan_);
  }
  PsfAccumulator(const PsfAccumulator&) = delete;
  PsfAccumulator& operator=(const PsfAccumulator&) = delete;

  // Adds |FFT(P exp(2 pi i r / lambda))|^2 of residual r (at the pupil points) to direction
  // d's PSF of reconstructor `which`, with thread `t`'s buffer.
  void add(int d, int which, const Eigen::VectorXd& r, double wavelength_m, int t) {
    accumulate(r, wavelength_m, t, sums_[std::size_t(d)][std::size_t(which)]);
  }
  void accumulate(const Eigen::VectorXd& r, double wavelength_m, int t, Eigen::ArrayXXd& sum) {
    std::complex<double>* buf = buffers_[std::size_t(t)].data();
    std::fill(buf, buf + buffers_[std::size_t(t)].size(), std::complex<double>(0, 0));
    const int fnx = pupil_.grid().nx;
    for (Index p = 0; p < pupil_.n_points(); ++p) {
      const Index f = pupil_.point_index(p);
      const Index i = f % fnx, j = f / fnx;
      buf[std::size_t(j * nx_ + i)] = std::polar(1.0, 2 * kPi * r[p] / wavelength_m);
    }
    fftw_execute_dft(plan_, reinterpret_cast<fftw_complex*>(buf),
                     reinterpret_cast<fftw_complex*>(buf));
    for (int j = 0; j < ny_; ++j)
      for (int i = 0; i < nx_; ++i)  // centred: frequency 0 at (nx/2, ny/2)
        sum((i + nx_ / 2) % nx_, (j + ny_ / 2) % ny_) += std::norm(buf[std::size_t(j) * nx_ + i]);
  }
  // The perfect PSF (no residual), relative to its peak, on thread 0's buffer.
  Eigen::ArrayXXd perfect() {
    Eigen::ArrayXXd out = Eigen::ArrayXXd::Zero(nx_, ny_);
    accumulate(Eigen::VectorXd::Zero(pupil_.n_points()), 1.0, 0, out);
    return out / (double(pupil_.n_points()) * double(pupil_.n_points()));
  }
  // The PSFs relative to the perfect PSF's peak (n_points^2), over `frames` frames.
  std::vector<std::array<Eigen::ArrayXXd, 2>> result(int frames) const {
    const double peak = double(pupil_.n_points()) * double(pupil_.n_points()) * frames;
    auto out = sums_;
    for (auto& s : out)
      for (auto& a : s) a /= peak;
    return out;
  }

 private:
  const FinePupil& pupil_;
  int nx_, ny_;
  std::vector<FftwBuffer<std::complex<double>>> buffers_;
  std::vector<std::array<Eigen::ArrayXXd, 2>> sums_;
  fftw_plan plan_ = nullptr;
};

template <class T>
Result run(const SystemGeometry& g, const AtmosphereConfig& atmosphere, const Options& o) {
  const auto t0 = std::chrono::steady_clock::now();
  GeometryConfig single_config = g.config();
  single_config.offsets_frames = {0};
  const SystemGeometry single(std::move(single_config));
  GeometryConfig multi_config = g.config();
  multi_config.layers =
      wind_with_error(g.layers(), o.wind_error_parallel_ms, o.wind_error_perpendicular_ms);
  const SystemGeometry multi(std::move(multi_config));

  ReconstructorOptions ro;
  ro.iterations = o.iterations;
  ro.threads = o.threads;
  Reconstructor<T> rec_single(single, ro), rec_multi(multi, ro);
  // The check pair (Options::check_*): the same models, started at frame check_start.
  std::unique_ptr<Reconstructor<T>> check_single, check_multi;
  const int check_start = o.check_burn_in >= 0 ? o.burn_in - o.check_burn_in : 0;
  if (o.check()) {
    ReconstructorOptions rc = ro;
    if (o.check_iterations > 0) rc.iterations = o.check_iterations;
    check_single = std::make_unique<Reconstructor<T>>(single, rc);
    check_multi = std::make_unique<Reconstructor<T>>(multi, rc);
  }
  // The on-line model: no wind, on the grids of the configured winds.
  std::unique_ptr<Reconstructor<T>> rec_online;
  std::unique_ptr<OnlineEstimator<T>> estimator;
  if (o.online) {
    GeometryConfig still = g.config();
    for (Layer& l : still.layers) l.wind_x_ms = l.wind_y_ms = 0.0;
    rec_online = std::make_unique<Reconstructor<T>>(SystemGeometry(std::move(still), g), ro);
    OnlineEstimatorOptions eo = o.online_estimator;
    eo.apply = true;
    estimator = std::make_unique<OnlineEstimator<T>>(*rec_online, eo);
  }
  std::uint64_t pushed = 0;
  std::string window_error;  // the estimator's error when the last window was published

  const int n_frames = o.burn_in + o.frames;
  sim::ScreenOptions so;
  so.duration_s = (n_frames + o.lag_frames) / g.frame_rate_hz();
  so.boiling = o.boiling;
  sim::FrozenFlowAtmosphere atm(atmosphere, g, o.seed, so);
  const sim::ShTelemetry wfs(g, atm, o.sim_oversampling, o.seed + 1, o.noise, o.noise_draw);
  const FinePupil pupil(g.telescope(), rec_single.science_nodes(), o.fine_sampling);

  const int n_dir = int(g.science().size());
  struct Sums {
    double s_single = 0, s_multi = 0, v_single = 0, v_multi = 0, s_online = 0, v_online = 0;
    double s_check_single = 0, s_check_multi = 0;
  };
  std::vector<Sums> sums(static_cast<std::size_t>(n_dir));
  Result result;
  Eigen::VectorXd slopes(g.n_slopes());
  Vec<T> frame(g.n_slopes());
  const int threads = o.threads > 0 ? o.threads : omp_get_max_threads();
  std::unique_ptr<PsfAccumulator> psf;
  const int residual_frame = o.residual_frame < 0 ? o.frames - 1 : o.residual_frame;
  if (o.images || o.strehl_box_rad > 0 || o.ee_box_rad > 0) {
    psf = std::make_unique<PsfAccumulator>(pupil, n_dir, threads);
    result.images.fine = pupil.grid();
    result.images.psf_pixel_rad = o.wavelength_m / (2.0 * pupil.grid().nx * pupil.grid().dx);
    if (o.images) {
      result.images.residual_frame = residual_frame;
      result.images.residual.resize(std::size_t(n_dir));
    }
  }
  for (int k = 0; k < n_frames; ++k) {
    // A boiling atmosphere: the keyframes from this frame's WFS time to its science time.
    atm.advance(wfs.frame_time(k), wfs.frame_time(k + o.lag_frames));
    wfs.frame(wfs.frame_time(k), slopes);
    frame = slopes.cast<T>();
    result.frames_not_ok_single += rec_single.reconstruct(frame).ok() ? 0 : 1;
    result.frames_not_ok_multi += rec_multi.reconstruct(frame).ok() ? 0 : 1;
    if (check_single && k >= check_start) {
      result.frames_not_ok_check += check_single->reconstruct(frame).ok() ? 0 : 1;
      result.frames_not_ok_check += check_multi->reconstruct(frame).ok() ? 0 : 1;
    }
    if (estimator) {
      result.online.frames_not_ok += rec_online->reconstruct(frame).ok() ? 0 : 1;
      const auto ring = std::uint64_t(estimator->options().ring_frames);
      while (pushed - estimator->consumed() >= ring)
        std::this_thread::sleep_for(std::chrono::microseconds(100));
      if (estimator->push(frame, std::uint64_t(k))) ++pushed;
      // Fed frames so far; at the end of a window, wait for its estimate (and update).
      const auto fed = std::uint64_t(k) / std::uint64_t(estimator->options().feed_every) + 1;
      if (std::uint64_t(k) % std::uint64_t(estimator->options().feed_every) == 0 &&
          fed % std::uint64_t(estimator->window_frames()) == 0) {
        const std::uint64_t want = fed / std::uint64_t(estimator->window_frames());
        const auto since = std::chrono::steady_clock::now();
        for (;;) {
          const OnlineEstimate e = estimator->latest();
          if (e.windows >= want) break;
          // A failed window restarts the estimator's count: the windows no longer line up.
          // (With the profile, its own refusals publish errors too: the timeout decides.)
          if (!o.online_estimator.profile && e.error != window_error)
            throw std::runtime_error("moao: the on-line estimator failed in window " +
                                     std::to_string(want) + ": " + e.error);
          if (std::chrono::steady_clock::now() - since > std::chrono::minutes(10))
            throw std::runtime_error("moao: the on-line estimator published no estimate for "
                                     "window " +
                                     std::to_string(want) + " in 10 minutes");
          std::this_thread::sleep_for(std::chrono::microseconds(200));
        }
        window_error = estimator->latest().error;
        result.online.window_end_frames.push_back(k);
      }
    }
    if (o.progress) o.progress(k + 1, n_frames);
    if (k < o.burn_in) continue;
    const double t = wfs.frame_time(k + o.lag_frames);
#pragma omp parallel num_threads(threads) if (n_dir > 1)
    {
      Eigen::VectorXd truth(pupil.grid().size()), r;
#pragma omp for schedule(static)
      for (int d = 0; d < n_dir; ++d) {
        wfs.science_phase(g.science()[std::size_t(d)], t, pupil.grid(), truth);
        Sums& s = sums[std::size_t(d)];
        if (rec_online) {
          pupil.residual(truth, rec_online->science(d), r);
          s.s_online += strehl(r, o.wavelength_m);
          s.v_online += std::pow(rms_nm(r), 2);
        }
        if (check_single) {
          pupil.residual(truth, check_single->science(d), r);
          s.s_check_single += strehl(r, o.wavelength_m);
          pupil.residual(truth, check_multi->science(d), r);
          s.s_check_multi += strehl(r, o.wavelength_m);
        }
        for (int which = 0; which < 2; ++which) {
          if (which == 0)
            pupil.residual(truth, rec_single.science(d), r);
          else
            pupil.residual(truth, rec_multi.science(d), r);
          (which == 0 ? s.s_single : s.s_multi) += strehl(r, o.wavelength_m);
          (which == 0 ? s.v_single : s.v_multi) += std::pow(rms_nm(r), 2);
          if (!psf) continue;
          psf->add(d, which, r, o.wavelength_m, omp_get_thread_num());
          if (o.images && k - o.burn_in == residual_frame) {
            Eigen::VectorXd map = Eigen::VectorXd::Constant(
                pupil.grid().size(), std::numeric_limits<double>::quiet_NaN());
            for (Index p = 0; p < pupil.n_points(); ++p) map[pupil.point_index(p)] = r[p];
            result.images.residual[std::size_t(d)][std::size_t(which)] = std::move(map);
          }
        }
      }
    }
  }
  result.multi_offsets_frames = g.offsets_frames();
  for (int d = 0; d < n_dir; ++d) {
    const Sums& s = sums[std::size_t(d)];
    result.directions.push_back({g.science()[std::size_t(d)], s.s_single / o.frames,
                                 s.s_multi / o.frames, std::sqrt(s.v_single / o.frames),
                                 std::sqrt(s.v_multi / o.frames)});
    result.directions.back().strehl_online = s.s_online / o.frames;
    result.directions.back().residual_nm_online = std::sqrt(s.v_online / o.frames);
    result.directions.back().strehl_check_single = s.s_check_single / o.frames;
    result.directions.back().strehl_check_multi = s.s_check_multi / o.frames;
  }
  if (estimator) {
    const OnlineEstimate e = estimator->latest();
    OnlineResult& on = result.online;
    on.windows = e.windows;
    on.applied = e.applied;
    on.profiles = e.profiles;
    on.dropped = estimator->dropped();
    on.wind_x_ms = e.wind_x_ms;
    on.wind_y_ms = e.wind_y_ms;
    on.reliable = e.reliable;
    on.cn2_fraction = e.cn2_fraction;
    on.error = e.error;
  }
  if (psf) {
    std::vector<std::array<Eigen::ArrayXXd, 2>> psfs = psf->result(o.frames);
    const int nx = int(psfs[0][0].rows()), ny = int(psfs[0][0].cols()), cx = nx / 2, cy = ny / 2;
    const double pixel = result.images.psf_pixel_rad;
    // A box of side `side` centred on the PSF's centre, clipped to its field: its sum over
    // an image, and the side it has.
    struct Box {
      int x0, x1, y0, y1;
      [[nodiscard]] double sum(const Eigen::ArrayXXd& a) const {
        return a.block(x0, y0, x1 - x0 + 1, y1 - y0 + 1).sum();
      }
    };
    auto box_of = [&](double side, double& used) {
      const int h = int(std::floor(0.5 * side / pixel));  // whole pixels each side
      const Box b{std::max(0, cx - h), std::min(nx - 1, cx + h), std::max(0, cy - h),
                  std::min(ny - 1, cy + h)};
      used = std::min(b.x1 - b.x0 + 1, b.y1 - b.y0 + 1) * pixel;
      return b;
    };
    if (o.strehl_box_rad > 0) {
      // The paper's Strehl: the PSF's peak over its light in the box, against the perfect
      // PSF's the same way.
      const Box box = box_of(o.strehl_box_rad, result.strehl_box_rad);
      const double e_perfect = box.sum(psf->perfect());
      for (int d = 0; d < n_dir; ++d) {
        DirectionResult& r = result.directions[std::size_t(d)];
        const auto& p = psfs[std::size_t(d)];
        r.strehl_box_single = p[0](cx, cy) / box.sum(p[0]) * e_perfect;
        r.strehl_box_multi = p[1](cx, cy) / box.sum(p[1]) * e_perfect;
      }
    }
    if (o.ee_box_rad > 0) {
      const Box box = box_of(o.ee_box_rad, result.ee_box_rad);
      for (int d = 0; d < n_dir; ++d) {
        DirectionResult& r = result.directions[std::size_t(d)];
        const auto& p = psfs[std::size_t(d)];
        r.ee_single = box.sum(p[0]) / p[0].sum();
        r.ee_multi = box.sum(p[1]) / p[1].sum();
      }
    }
    if (o.images) result.images.psf = std::move(psfs);
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace

Result simulate(const SystemGeometry& g, const AtmosphereConfig& atmosphere, const Options& o) {
  check(g.n_offsets() >= 2, "time offsets " + std::to_string(g.n_offsets() - 1) +
                                " past: the multi time-step reconstructor needs at least one");
  check(!g.science().empty(), "no science direction: expected at least one to evaluate");
  constexpr long kMaxFrames = 10'000'000;
  auto in = [](const char* name, long v, long min, long max) {
    check(v >= min && v <= max, std::string(name) + " = " + std::to_string(v) + ": expected " +
                                    std::to_string(min) + " to " + std::to_string(max));
  };
  in("frames", o.frames, 1, kMaxFrames);
  in("burn_in", o.burn_in, 0, kMaxFrames);
  in("lag_frames", o.lag_frames, 0, kMaxFrames);
  in("iterations", o.iterations, 1, kMaxIterations);
  in("fine_sampling", o.fine_sampling, 1, kMaxFineSampling);
  check(o.check_burn_in >= -1 && o.check_burn_in <= o.burn_in,
        "check_burn_in = " + std::to_string(o.check_burn_in) +
            ": expected -1 (the main pair's) or 0 to burn_in = " + std::to_string(o.burn_in));
  check(o.check_iterations == 0 ||
            (o.check_iterations >= 1 && o.check_iterations <= kMaxIterations),
        "check_iterations = " + std::to_string(o.check_iterations) +
            ": expected 0 (the main pair's) or 1 to " + std::to_string(kMaxIterations));
  in("sim_oversampling", o.sim_oversampling, 1, sim::kMaxSimOversampling);
  check(o.strehl_box_rad >= 0 && std::isfinite(o.strehl_box_rad),
        "strehl_box_rad = " + std::to_string(o.strehl_box_rad) + ": expected 0 or a box > 0");
  check(o.ee_box_rad >= 0 && std::isfinite(o.ee_box_rad),
        "ee_box_rad = " + std::to_string(o.ee_box_rad) + ": expected 0 or a box > 0");
  check(long(o.frames) + o.burn_in + o.lag_frames <= kMaxFrames,
        "frames + burn_in + lag_frames = " +
            std::to_string(long(o.frames) + o.burn_in + o.lag_frames) +
            ": expected at most 10,000,000");
  check(o.residual_frame >= -1 && o.residual_frame < o.frames,
        "residual_frame = " + std::to_string(o.residual_frame) +
            ": expected -1 (the last) or an evaluated frame, 0 to frames - 1");
  check(o.wavelength_m > 0 && std::isfinite(o.wavelength_m),
        "wavelength_m = " + std::to_string(o.wavelength_m) + ": expected > 0");
  check(std::isfinite(o.wind_error_parallel_ms) && std::isfinite(o.wind_error_perpendicular_ms),
        "wind errors " + std::to_string(o.wind_error_parallel_ms) + ", " +
            std::to_string(o.wind_error_perpendicular_ms) + " m/s: expected finite values");
  return o.single_precision ? run<float>(g, atmosphere, o) : run<double>(g, atmosphere, o);
}

}  // namespace tomo::moao
