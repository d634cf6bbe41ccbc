#include "engine/reconstructor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <type_traits>

#include "operators/normal_operator.hpp"
#include "preconditioners/identity.hpp"
#include "preconditioners/jacobi.hpp"

namespace tomo {

const char* to_string(PreconditionerKind p) {
  switch (p) {
    case PreconditionerKind::kFourier: return "fd";
    case PreconditionerKind::kJacobi: return "jacobi";
    case PreconditionerKind::kIdentity: return "none";
  }
  return "unknown";
}

template <class T>
struct Reconstructor<T>::Model {
  Model(const SystemGeometry& geom, const ReconstructorOptions& o)
      : g(geom),
        a(geom, o.threads),
        identity(geom.n_unknowns()),
        advection(geom, seen_by_wfs(geom)) {
    for (int b = 0; b < a.model().n_beams(); ++b) base.push_back(a.model().weight(b));
    if (o.preconditioner == PreconditionerKind::kFourier) {
      FourierOptions fo = o.fourier;
      fo.threads = o.threads;
      if constexpr (std::is_same_v<T, double>) {
        if (o.fourier_in_float)
          fourier_in_float = std::make_unique<FourierPreconditionerInFloat>(geom, fo);
      }
      if (!fourier_in_float) fourier = std::make_unique<FourierPreconditioner<T>>(geom, fo);
    } else if (o.preconditioner == PreconditionerKind::kJacobi) {
      jacobi = std::make_unique<JacobiPreconditioner<T>>(geom, a);
    }
    const Grid nodes = geom.wfs[0].nodes(geom.oversampling);
    for (const Direction& d : geom.science) science.emplace_back(geom, nodes, GuideStar{d}, 0.0);
  }
  PcgSummary solve(ConstVecView<T> b, VecView<T> x, PcgWorkspace<T>& ws,
                   const PcgOptions& po) const noexcept {
    if (fourier) return solve_pcg(a, *fourier, b, x, ws, po);
    if constexpr (std::is_same_v<T, double>) {
      if (fourier_in_float) return solve_pcg(a, *fourier_in_float, b, x, ws, po);
    }
    if (jacobi) return solve_pcg(a, *jacobi, b, x, ws, po);
    return solve_pcg(a, identity, b, x, ws, po);
  }

  SystemGeometry g;
  NormalOperator<T> a;
  std::vector<NoiseWeight<T>> base;  // per beam, before masking
  std::unique_ptr<FourierPreconditioner<T>> fourier;
  std::unique_ptr<FourierPreconditionerInFloat> fourier_in_float;  // double only
  std::unique_ptr<JacobiPreconditioner<T>> jacobi;
  IdentityPreconditioner<T> identity;
  Advection<T> advection;  // keeps the accumulated sub-cell displacement between frames
  std::vector<RayTrace<T>> science;
};

template <class T>
Reconstructor<T>::Reconstructor(const SystemGeometry& g, ReconstructorOptions options)
    : options_(options),
      model_(std::make_unique<Model>(g, options)),
      latest_(g),
      depth_(g.offsets_frames.back() + 1),
      frame_slopes_(g.n_slopes()),
      ws_(g.n_unknowns()) {
  if (options.iterations < 1)
    throw std::invalid_argument("ReconstructorOptions::iterations: got " +
                                std::to_string(options.iterations) + ", expected >= 1");
  if (options.threads < 0)
    throw std::invalid_argument("ReconstructorOptions::threads: got " +
                                std::to_string(options.threads) + ", expected >= 0");
  Index valid = 0;
  for (int w = 0; w < g.n_wfs(); ++w) {
    wfs_slope_offset_.push_back(g.wfs_slope_offset(w));
    wfs_valid_offset_.push_back(valid);
    valid += g.wfs[w].n_valid();
  }
  wfs_valid_offset_.push_back(valid);
  history_ = Mat<T>::Zero(frame_slopes_, depth_);
  keep_.assign(std::size_t(valid) * depth_, 0);
  flag_next_.assign(std::size_t(valid), 0);
  stacked_ = Vec<T>::Zero(frame_slopes_ * g.n_offsets());
  b_ = Vec<T>::Zero(g.n_unknowns());
  x_ = Vec<T>::Zero(g.n_unknowns());
  x_start_ = Vec<T>::Zero(g.n_unknowns());
  step_ = Vec<T>::Zero(g.n_unknowns());
  a_step_ = Vec<T>::Zero(g.n_unknowns());
  science_nodes_ = g.wfs[0].nodes(g.oversampling);
  for (int k = 0; k < int(g.science.size()); ++k)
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
  if (wfs < 0 || wfs + 1 >= int(wfs_valid_offset_.size())) return false;
  const Index i = wfs_valid_offset_[wfs] + s;
  if (s < 0 || i >= wfs_valid_offset_[wfs + 1]) return false;
  flag_next_[i] = 1;
  return true;
}

template <class T>
bool Reconstructor<T>::flag_wfs(int wfs) noexcept {
  if (wfs < 0 || wfs + 1 >= int(wfs_valid_offset_.size())) return false;
  for (Index i = wfs_valid_offset_[wfs]; i < wfs_valid_offset_[wfs + 1]; ++i) flag_next_[i] = 1;
  return true;
}

template <class T>
void Reconstructor<T>::reset() noexcept {
  start_ = frames_;
  model_->advection.reset();
  x_.setZero();
  history_.setZero();
  std::fill(keep_.begin(), keep_.end(), 0);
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
  const int slot = int(frames_ % std::uint64_t(depth_));
  const Index n_valid_total = wfs_valid_offset_.back();
  unsigned char* keep = keep_.data() + std::size_t(slot) * n_valid_total;

  // 1. Sanitise into the history: a subaperture with a non-finite slope, or flagged, gets
  //    zero weight and zero slopes for this frame.
  T* frame = history_.col(slot).data();
  for (int w = 0; w < g.n_wfs(); ++w) {
    const Index nv = g.wfs[w].n_valid();
    const T* in = slopes.data() + wfs_slope_offset_[w];
    T* out = frame + wfs_slope_offset_[w];
    bool whole = true;
    for (Index s = 0; s < nv; ++s) {
      const Index v = wfs_valid_offset_[w] + s;
      const bool finite = std::isfinite(in[s]) && std::isfinite(in[nv + s]);
      const bool flagged = flag_next_[v] != 0;
      whole = whole && flagged;
      if (flagged) ++status.flagged_subapertures;
      else if (!finite) ++status.nonfinite_subapertures;
      keep[v] = (finite && !flagged) ? 1 : 0;
      out[s] = keep[v] ? in[s] : T(0);
      out[nv + s] = keep[v] ? in[nv + s] : T(0);
      flag_next_[v] = 0;
    }
    if (whole && nv > 0) ++status.flagged_wfs;
  }

  // 2. Beams of the offsets in the history, with the masks of the frames they see.
  ForwardModel<T>& model = m.a.model();
  for (int k = 0; k < g.n_offsets(); ++k) {
    const std::uint64_t back = std::uint64_t(g.offsets_frames[k]);
    const bool have = frames_ - start_ >= back;
    if (have) ++status.offsets_used;
    const int past = int((frames_ + std::uint64_t(depth_) - back % std::uint64_t(depth_)) %
                         std::uint64_t(depth_));
    for (int w = 0; w < g.n_wfs(); ++w) {
      const int beam = k * g.n_wfs() + w;
      model.set_active(beam, have);
      if (!have) continue;
      model.weight(beam).assign_masked(
          m.base[beam], keep_.data() + std::size_t(past) * n_valid_total + wfs_valid_offset_[w]);
      stacked_.segment(model.beam_slope_offset(beam), g.wfs[w].n_slopes()) =
          history_.col(past).segment(wfs_slope_offset_[w], g.wfs[w].n_slopes());
    }
  }
  m.a.rhs(stacked_, b_);

  // 3. Warm start and a fixed number of iterations.
  PcgOptions po;
  po.max_iterations = options_.iterations;
  po.threads = m.a.model().threads();
  // The previous-solution start solves x_ in place: solve_pcg writes its x only when the
  // solve ends sound, so a failed frame keeps the previous solution, with no copies.
  const bool in_place = options_.warm_start == WarmStart::kPrevious;
  switch (options_.warm_start) {
    case WarmStart::kNone: x_start_.setZero(); break;
    case WarmStart::kPrevious: break;
    case WarmStart::kAdvected: {
      // x0 = x + beta (S x - x), beta in [0, 1] minimising the energy 1/2 x'Ax - b'x along
      // the step: never further from the solution in the A-norm than the previous solution.
      // Done every frame (also when no layer moved this frame), for a stable cost.
      m.advection.apply(x_.data(), x_start_.data());
      step_ = x_start_ - x_;
      m.a.apply(x_, ws_.q);
      ws_.r = b_ - ws_.q;  // r = b - A x
      m.a.apply(step_, a_step_);
      const double curvature = static_cast<double>(step_.dot(a_step_));
      const double slope = static_cast<double>(step_.dot(ws_.r));
      const double beta =
          curvature > 0 && std::isfinite(slope) ? std::clamp(slope / curvature, 0.0, 1.0) : 0.0;
      x_start_ = x_ + T(beta) * step_;
      ws_.r -= T(beta) * a_step_;
      po.residual_given = true;
      break;
    }
  }
  const PcgSummary sum = m.solve(b_, in_place ? x_ : x_start_, ws_, po);
  status.solver = sum.status;
  status.iterations = sum.iterations;

  // 4. Keep the solution only when it is sound; project it to the science directions.
  if (sum.ok() && !in_place) x_ = x_start_;
  for (int k = 0; k < n_science(); ++k) m.science[k].apply(x_, science_[k]);
  ++frames_;
  return status;
}

template <class T>
template <class Edit>
void Reconstructor<T>::update_with(Edit&& edit) {
  std::lock_guard<std::mutex> serial(update_mutex_);
  SystemGeometry g;
  {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    g = latest_;
  }
  const SystemGeometry before = g;
  edit(g);  // may throw: nothing has changed yet
  if (g.n_layers() != before.n_layers() || g.n_wfs() != before.n_wfs() ||
      g.offsets_frames != before.offsets_frames)
    throw std::invalid_argument("Reconstructor::update: layers, WFS and offsets must not change");
  g.grids = before.grids;  // the grids stay; RayTrace refuses footprints that leave them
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
void Reconstructor<T>::update(SystemGeometry g) {
  update_with([&](SystemGeometry& target) { target = std::move(g); });
}

template <class T>
void Reconstructor<T>::update_wind(const std::vector<double>& wind_x_ms,
                                   const std::vector<double>& wind_y_ms) {
  update_with([&](SystemGeometry& g) {
    if (int(wind_x_ms.size()) != g.n_layers() || int(wind_y_ms.size()) != g.n_layers())
      throw std::invalid_argument("update_wind: one wind vector per reconstruction layer");
    for (int l = 0; l < g.n_layers(); ++l) {
      if (!std::isfinite(wind_x_ms[l]) || !std::isfinite(wind_y_ms[l]))
        throw std::invalid_argument("update_wind: non-finite wind for layer " + std::to_string(l));
      g.layers[l].wind_x_ms = wind_x_ms[l];
      g.layers[l].wind_y_ms = wind_y_ms[l];
    }
  });
}

template <class T>
void Reconstructor<T>::update_profile(const std::vector<double>& cn2_fractions) {
  update_with([&](SystemGeometry& g) {
    if (int(cn2_fractions.size()) != g.n_layers())
      throw std::invalid_argument("update_profile: one Cn2 fraction per reconstruction layer");
    double sum = 0;
    for (int l = 0; l < g.n_layers(); ++l) {
      if (!(cn2_fractions[l] > 0) || !std::isfinite(cn2_fractions[l]))
        throw std::invalid_argument("update_profile: Cn2 fraction of layer " +
                                    std::to_string(l) + " must be > 0");
      g.layers[l].cn2_fraction = cn2_fractions[l];
      sum += cn2_fractions[l];
    }
    if (std::abs(sum - 1.0) > 1e-3)
      throw std::invalid_argument("update_profile: fractions sum to " + std::to_string(sum) +
                                  ", expected 1 (+-1e-3)");
  });
}

template <class T>
void Reconstructor<T>::update_noise(const std::vector<double>& sigma_rad) {
  update_with([&](SystemGeometry& g) {
    if (int(sigma_rad.size()) != g.n_wfs())
      throw std::invalid_argument("update_noise: one slope noise per WFS");
    for (int w = 0; w < g.n_wfs(); ++w) {
      if (!(sigma_rad[w] > 0) || !std::isfinite(sigma_rad[w]))
        throw std::invalid_argument("update_noise: sigma of WFS " + std::to_string(w) +
                                    " must be > 0");
      g.wfs[w].noise.sigma_rad = sigma_rad[w];
    }
  });
}

template class Reconstructor<float>;
template class Reconstructor<double>;

}  // namespace tomo
