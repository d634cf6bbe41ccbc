#include "engine/reconstructor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "core/config.hpp"
#include "core/turbulence.hpp"
#include "operators/frame_weights.hpp"
#include "operators/normal_operator.hpp"

namespace tomo {

template <class T>
struct Reconstructor<T>::Model {
  Model(const SystemGeometry& geom, const ReconstructorOptions& o)
      : g(geom),
        base(geom),
        frame(geom),
        a(geom, frame, o.threads),
        preconditioner(geom, a, o.preconditioner_options()),
        start_preconditioner(
            o.start_preconditioner && *o.start_preconditioner != o.preconditioner
                ? std::make_unique<Preconditioner<T>>(geom, a, o.start_preconditioner_options())
                : nullptr),
        warm(geom, o.warm_start),
        max_rms(kPlausibleFactor *
                std::sqrt(von_karman_opd_variance(geom.r0_m(), geom.outer_scale_m(), 1.0))) {
    const Grid nodes = geom.wfs()[0].nodes(geom.oversampling());
    for (const Direction& d : geom.science()) science.emplace_back(geom, nodes, GuideStar{d}, 0.0);
    for (int w = 0; w < geom.n_wfs(); ++w) {
      double limit = o.outlier_sigma > 0 ? o.outlier_sigma * expected_slope_rms(geom, w)
                                         : std::numeric_limits<double>::infinity();
      if (o.max_slope_rad > 0) limit = std::min(limit, o.max_slope_rad);
      slope_limit.push_back(static_cast<T>(limit));
    }
  }

  SystemGeometry g;
  FrameWeights<T> base;   // per beam, the WFS's weights before masking
  FrameWeights<T> frame;  // this frame's: base masked by the history's keep flags
  NormalOperator<T> a;    // reads `frame`
  Preconditioner<T> preconditioner;
  std::unique_ptr<Preconditioner<T>> start_preconditioner;  // for the start frames, if other
  WarmStarter<T> warm;  // keeps the accumulated sub-cell displacement between frames
  std::vector<RayTrace<T>> science;
  std::vector<T> slope_limit;  // per WFS: the largest |slope| kept
  double max_rms;              // the plausible solution's largest rms
};

// The geometry's noise, checked for a float reconstructor (kMinFloatSigmaRad).
template <class T>
const SystemGeometry& checked_noise(const SystemGeometry& g) {
  if constexpr (std::is_same_v<T, float>) {
    for (int w = 0; w < g.n_wfs(); ++w)
      if (!(g.wfs()[w].noise.sigma_rad >= kMinFloatSigmaRad))
        throw std::invalid_argument(
            "wfs[" + std::to_string(w) + "].noise.sigma_rad: got " +
            format_number(g.wfs()[w].noise.sigma_rad) +
            ", expected >= " + format_number(kMinFloatSigmaRad) +
            " rad in float (below, the weights exceed what the float normal equations resolve; "
            "use double precision)");
  }
  return g;
}

// The options, checked before anything is built from them (a thread count beyond what the
// OpenMP runtime survives would crash the building of the model).
static ReconstructorOptions checked(const ReconstructorOptions& options) {
  if (options.iterations < 1 || options.iterations > kMaxIterations)
    throw std::invalid_argument("ReconstructorOptions::iterations: got " +
                                std::to_string(options.iterations) + ", expected 1 to " +
                                std::to_string(kMaxIterations));
  if (!(options.outlier_sigma >= 0 && std::isfinite(options.outlier_sigma)))
    throw std::invalid_argument("ReconstructorOptions::outlier_sigma: got " +
                                format_number(options.outlier_sigma) +
                                ", expected a finite number >= 0 (0: no outlier test)");
  if (!(options.max_slope_rad >= 0 && std::isfinite(options.max_slope_rad)))
    throw std::invalid_argument("ReconstructorOptions::max_slope_rad: got " +
                                format_number(options.max_slope_rad) +
                                ", expected a finite angle >= 0 rad (0: no range)");
  if (options.residual_period < 1 || options.residual_period > kMaxResidualPeriod)
    throw std::invalid_argument("ReconstructorOptions::residual_period: got " +
                                std::to_string(options.residual_period) + ", expected 1 to " +
                                std::to_string(kMaxResidualPeriod));
  if (options.coarse_spacing < kMinCoarseSpacing || options.coarse_spacing > kMaxCoarseSpacing)
    throw std::invalid_argument("ReconstructorOptions::coarse_spacing: got " +
                                std::to_string(options.coarse_spacing) + ", expected " +
                                std::to_string(kMinCoarseSpacing) + " to " +
                                std::to_string(kMaxCoarseSpacing) + " fine nodes");
  for (std::size_t l = 0; l < options.coarse_layer_spacings.size(); ++l)
    if (options.coarse_layer_spacings[l] < kMinCoarseSpacing ||
        options.coarse_layer_spacings[l] > kMaxCoarseSpacing)
      throw std::invalid_argument("ReconstructorOptions::coarse_layer_spacings[" +
                                  std::to_string(l) + "]: got " +
                                  std::to_string(options.coarse_layer_spacings[l]) + ", expected " +
                                  std::to_string(kMinCoarseSpacing) + " to " +
                                  std::to_string(kMaxCoarseSpacing) + " fine nodes");
  if (options.start_iterations < 0 || options.start_iterations > kMaxIterations)
    throw std::invalid_argument("ReconstructorOptions::start_iterations: got " +
                                std::to_string(options.start_iterations) + ", expected 0 (" +
                                "the frame's iterations) to " + std::to_string(kMaxIterations));
  if (options.threads < 0 || options.threads > max_threads())
    throw std::invalid_argument(
        "ReconstructorOptions::threads: got " + std::to_string(options.threads) +
        ", expected 0 (OpenMP's default) to " + std::to_string(max_threads()) +
        " (4 x the machine's hardware threads)");
  return options;
}

template <class T>
Reconstructor<T>::Reconstructor(const SystemGeometry& g, ReconstructorOptions options)
    : options_(checked(options)),
      model_(std::make_unique<Model>(checked_noise<T>(g), options_)),
      latest_(g),
      frame_slopes_(g.n_slopes()),
      history_(g),
      ws_(g.n_unknowns()) {
  beam_slopes_.assign(std::size_t(g.n_offsets()) * g.n_wfs(), nullptr);
  b_ = Vec<T>::Zero(g.n_unknowns());
  x_ = Vec<T>::Zero(g.n_unknowns());
  x_start_ = Vec<T>::Zero(g.n_unknowns());
  ax_ = Vec<T>::Zero(g.n_unknowns());
  science_nodes_ = g.wfs()[0].nodes(g.oversampling());
  for (int k = 0; k < int(g.science().size()); ++k)
    science_.push_back(Vec<T>::Zero(science_nodes_.size()));
}

template <class T>
Reconstructor<T>::~Reconstructor() = default;

template <class T>
const SystemGeometry& Reconstructor<T>::geometry() const {
  return model_->g;
}

template <class T>
bool Reconstructor<T>::flag_subaperture(int wfs, int s) noexcept {
  return history_.flag_subaperture(wfs, s);
}

template <class T>
bool Reconstructor<T>::flag_wfs(int wfs) noexcept {
  return history_.flag_wfs(wfs);
}

template <class T>
void Reconstructor<T>::reset() noexcept {
  model_->warm.reset();
  x_.setZero();
  ax_valid_ = false;
  cold_ = true;
  filling_ = true;
  for (Vec<T>& s : science_) s.setZero();
  history_.reset();
}

template <class T>
bool Reconstructor<T>::swap_in_pending() noexcept {
  std::unique_lock<std::mutex> lock(pending_mutex_, std::try_to_lock);
  if (!lock.owns_lock() || !pending_) return false;  // being published: next frame
  std::swap(model_, pending_);
  retired_ = std::move(pending_);  // moving a pointer: the old model is freed later
  has_pending_.store(false, std::memory_order_release);
  return true;
}

template <class T>
FrameStatus Reconstructor<T>::reconstruct(ConstVecView<T> slopes) noexcept {
  FrameStatus status;
  status.frame = frames_;
  if (slopes.size() != frame_slopes_) {
    status.wrong_size = true;
    return status;
  }
  if (has_pending_.load(std::memory_order_acquire)) status.model_updated = swap_in_pending();
  Model& m = *model_;
  const SystemGeometry& g = m.g;

  // 1. Into the history, sanitised: a subaperture with a non-finite slope, or flagged, is
  //    dropped from this frame.
  const typename SlopeHistory<T>::Counts counts =
      history_.push(slopes.data(), m.slope_limit.data(), m.a.model().threads());
  status.nonfinite_subapertures = counts.nonfinite_subapertures;
  status.flagged_subapertures = counts.flagged_subapertures;
  status.flagged_wfs = counts.flagged_wfs;
  status.outlier_subapertures = counts.outlier_subapertures;

  // 2. This frame's weights: the beams of the offsets in the history, each with the keep
  //    flags of the frame it sees; and b, from each beam's slopes where the history holds
  //    them. A change of A (weights, beams, model) ends the carried A x.
  bool a_changed = status.model_updated;
  for (int k = 0; k < g.n_offsets(); ++k) {
    const int back = g.offsets_frames()[k];
    const bool have = history_.has(back);
    if (have) ++status.offsets_used;
    for (int w = 0; w < g.n_wfs(); ++w) {
      const int beam = k * g.n_wfs() + w;
      if (!have) {
        a_changed |= m.frame.set_active(beam, false);
        continue;
      }
      a_changed |=
          m.frame.assign_masked(beam, m.base, history_.keep(back) + history_.wfs_valid_offset(w),
                                history_.all_kept(back, w));
      beam_slopes_[std::size_t(beam)] = history_.frame(back) + history_.wfs_slope_offset(w);
    }
  }
  if (a_changed) ax_valid_ = false;
  if (counts.kept == 0) {  // nothing new to solve with: hold the previous solution
    status.held = true;
    status.iterations = 0;
    ++frames_;
    return status;
  }
  m.a.rhs(beam_slopes_.data(), b_);

  // 3. Warm start and a fixed number of iterations.
  // A start frame: cold, or the first with every offset since.
  const bool full = status.offsets_used == g.n_offsets();
  const bool start = cold_ || (filling_ && full);
  status.start_frame = start;
  PcgOptions po;
  po.max_iterations =
      start && options_.start_iterations > 0 ? options_.start_iterations : options_.iterations;
  po.threads = m.a.model().threads();
  po.max_rms = m.max_rms;
  po.solution_in_workspace = true;  // swapped into x_ below: no copy
  // (Fixed-count mode only: there ws_.r is always the residual of the iterate it returns.)
  const bool carry = options_.warm_start == WarmStart::kPrevious && options_.residual_period > 1 &&
                     po.rel_tolerance == 0.0;
  if (carry && ax_valid_ && frames_carried_ + 1 < options_.residual_period) {
    detail::residual(b_, ax_, ws_.r, po.threads);  // r = b - A x, A x carried
    po.residual_given = true;
    ++frames_carried_;
  } else {
    po.residual_given = m.warm.prepare(m.a, b_, x_, x_start_, ws_);
    frames_carried_ = 0;
  }
  const bool in_place = m.warm.in_place();
  const Preconditioner<T>& pre =
      start && m.start_preconditioner ? *m.start_preconditioner : m.preconditioner;
  ws_.b_minus_r = carry ? &ax_ : nullptr;  // A x = b - r, for the next frame
  const PcgSummary sum = solve_pcg(m.a, pre, b_, in_place ? x_ : x_start_, ws_, po);
  ws_.b_minus_r = nullptr;
  if (sum.ok()) {
    cold_ = false;
    if (full) filling_ = false;
  }
  status.solver = sum.status;
  status.iterations = sum.iterations;
  ax_valid_ = carry && sum.ok();

  // 4. Keep the solution only when it is sound (else the frame leaves the history); project
  //    it to the science directions.
  if (sum.ok()) x_.swap(ws_.x);  // the solution; ws_.x is scratch again
  if (!sum.ok()) history_.drop_newest();
  trace_all(m.science, x_, science_, po.threads);
  ++frames_;
  return status;
}

template <class T>
template <class Edit>
void Reconstructor<T>::update_with(Edit&& edit) {
  std::lock_guard<std::mutex> serial(update_mutex_);
  std::optional<SystemGeometry> before;
  {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    before.emplace(latest_);
  }
  GeometryConfig config = before->config();
  edit(config);  // may throw: nothing has changed yet
  if (config.layers.size() != before->layers().size() ||
      config.wfs.size() != before->wfs().size() ||
      config.offsets_frames != before->offsets_frames())
    throw std::invalid_argument("Reconstructor::update: layers, WFS and offsets must not change");
  // The grids stay: the geometry refuses other grid spacings, and RayTrace (in the model)
  // footprints that leave the grids.
  SystemGeometry g(std::move(config), *before);
  auto fresh = std::make_unique<Model>(g, options_);  // throws before anything changes
  std::unique_ptr<Model> old;
  {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    old = std::move(retired_);
    if (pending_) old = std::move(pending_);  // an update not yet taken is superseded
    pending_ = std::move(fresh);
    latest_ = std::move(g);
    has_pending_.store(true, std::memory_order_release);
  }
  // `old` is freed here, outside both locks and off the real-time path.
}

template <class T>
void Reconstructor<T>::update(const SystemGeometry& g) {
  update_with([&](GeometryConfig& target) { target = g.config(); });
}

namespace {

// "NAME[i]: got V, expected WHAT": the one wording of a refused update value, which the C
// interface passes on behind its function's name.
[[noreturn]] void refuse(const char* name, std::size_t i, double value,
                         const std::string& expected) {
  throw std::invalid_argument(std::string(name) + "[" + std::to_string(i) + "]: got " +
                              format_number(value) + ", expected " + expected);
}

void check_count(const char* name, std::size_t got, int expected, const char* what) {
  if (got != std::size_t(expected))
    throw std::invalid_argument(std::string(name) + ": got " + std::to_string(got) +
                                " values, expected " + std::to_string(expected) + " (" + what +
                                ")");
}

}  // namespace

template <class T>
void Reconstructor<T>::update_wind(const std::vector<double>& wind_x_ms,
                                   const std::vector<double>& wind_y_ms) {
  update_with([&](GeometryConfig& g) {
    check_count("wind_x_ms", wind_x_ms.size(), int(g.layers.size()),
                "one per reconstruction layer");
    check_count("wind_y_ms", wind_y_ms.size(), int(g.layers.size()),
                "one per reconstruction layer");
    for (std::size_t l = 0; l < wind_x_ms.size(); ++l) {
      // Bounded as the configuration bounds them (a wind of 1e300 m/s would put the
      // footprints beyond any index before the grids refused it).
      if (!(std::abs(wind_x_ms[l]) <= kMaxWindMs))
        refuse("wind_x_ms", l, wind_x_ms[l], "a wind component of -200 to 200 m/s");
      if (!(std::abs(wind_y_ms[l]) <= kMaxWindMs))
        refuse("wind_y_ms", l, wind_y_ms[l], "a wind component of -200 to 200 m/s");
      g.layers[l].wind_x_ms = wind_x_ms[l];
      g.layers[l].wind_y_ms = wind_y_ms[l];
    }
  });
}

template <class T>
void Reconstructor<T>::update_profile(const std::vector<double>& cn2_fractions) {
  update_with([&](GeometryConfig& g) {
    check_count("cn2_fractions", cn2_fractions.size(), int(g.layers.size()),
                "one per reconstruction layer");
    double sum = 0;
    for (std::size_t l = 0; l < cn2_fractions.size(); ++l) {
      if (!(cn2_fractions[l] > 0) || !std::isfinite(cn2_fractions[l]))
        refuse("cn2_fractions", l, cn2_fractions[l], "a finite > 0");
      g.layers[l].cn2_fraction = cn2_fractions[l];
      sum += cn2_fractions[l];
    }
    if (std::abs(sum - 1.0) > 1e-3)
      throw std::invalid_argument("cn2_fractions: sum to " + format_number(sum) +
                                  ", expected 1 (+-1e-3)");
  });
}

template <class T>
void Reconstructor<T>::update_noise(const std::vector<double>& sigma_rad) {
  update_with([&](GeometryConfig& g) {
    check_count("sigma_rad", sigma_rad.size(), int(g.wfs.size()), "one per WFS");
    for (std::size_t w = 0; w < sigma_rad.size(); ++w) {
      if (!(sigma_rad[w] >= kMinSigmaRad && sigma_rad[w] <= kMaxSigmaRad))
        refuse("sigma_rad", w, sigma_rad[w], "a slope noise from 1e-10 to 1e-3 rad");
      // Elongated spots have a 2x2 covariance per subaperture from the detector model
      // (core/spot.hpp), which one rms cannot set: such a WFS takes only its own rms back.
      if (g.wfs[w].noise.elongation.on && sigma_rad[w] != g.wfs[w].noise.sigma_rad)
        refuse("sigma_rad", w, sigma_rad[w],
               "this WFS's own rms, " + format_number(g.wfs[w].noise.sigma_rad) +
                   " rad (its spots are elongated: its noise is the covariance of its detector "
                   "model per subaperture)");
      g.wfs[w].noise.sigma_rad = sigma_rad[w];
    }
  });
}

template class Reconstructor<float>;
template class Reconstructor<double>;

}  // namespace tomo
