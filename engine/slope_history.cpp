#include "engine/slope_history.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace tomo {

template <class T>
SlopeHistory<T>::SlopeHistory(const SystemGeometry& g)
    : depth_(g.offsets_frames().back() + 1), frame_slopes_(g.n_slopes()) {
  Index valid = 0;
  for (int w = 0; w < g.n_wfs(); ++w) {
    wfs_slope_offset_.push_back(g.wfs_slope_offset(w));
    wfs_valid_offset_.push_back(valid);
    n_valid_wfs_.push_back(g.wfs()[w].n_valid());
    valid += g.wfs()[w].n_valid();
  }
  wfs_valid_offset_.push_back(valid);
  slopes_.assign(std::size_t(frame_slopes_) * depth_, T(0));
  keep_.assign(std::size_t(valid) * depth_, 0);
  all_kept_.assign(n_valid_wfs_.size() * depth_, 0);
  flag_next_.assign(std::size_t(valid), 0);
  wfs_counts_.resize(n_valid_wfs_.size());
}

template <class T>
bool SlopeHistory<T>::flag_subaperture(int wfs, int s) noexcept {
  if (wfs < 0 || wfs >= int(n_valid_wfs_.size())) return false;
  if (s < 0 || s >= n_valid_wfs_[std::size_t(wfs)]) return false;
  flag_next_[std::size_t(wfs_valid_offset_[wfs] + s)] = 1;
  return true;
}

template <class T>
bool SlopeHistory<T>::flag_wfs(int wfs) noexcept {
  if (wfs < 0 || wfs >= int(n_valid_wfs_.size())) return false;
  std::fill(flag_next_.begin() + wfs_valid_offset_[wfs],
            flag_next_.begin() + wfs_valid_offset_[wfs + 1], 1);
  return true;
}

template <class T>
typename SlopeHistory<T>::Counts SlopeHistory<T>::push(const T* slopes, const T* limits,
                                                       int threads) noexcept {
  ++pushed_;
  T* frame = slopes_.data() + std::size_t(slot(0)) * frame_slopes_;
  unsigned char* keep = keep_.data() + std::size_t(slot(0)) * n_valid();
  unsigned char* all_kept = all_kept_.data() + std::size_t(slot(0)) * n_valid_wfs_.size();
  const int n_wfs = int(n_valid_wfs_.size());
  // WFS w on thread w % threads (schedule(static, 1)), as the data term hands out its beams:
  // the thread that stores a WFS's slopes is the one that reads them next.
#pragma omp parallel for schedule(static, 1) num_threads(std::max(1, threads))
  for (int w = 0; w < n_wfs; ++w) {
    Counts& counts = wfs_counts_[std::size_t(w)];
    counts = Counts{};
    const Index nv = n_valid_wfs_[w];
    const T* in = slopes + wfs_slope_offset_[w];
    T* out = frame + wfs_slope_offset_[w];
    const T limit = limits != nullptr ? limits[w] : std::numeric_limits<T>::infinity();
    bool whole = true;
    Index kept = 0;
    for (Index s = 0; s < nv; ++s) {
      const Index v = wfs_valid_offset_[w] + s;
      const bool finite = std::isfinite(in[s]) && std::isfinite(in[nv + s]);
      const bool flagged = flag_next_[v] != 0;
      const bool outlier = finite && !(std::abs(in[s]) <= limit && std::abs(in[nv + s]) <= limit);
      whole = whole && flagged;
      if (flagged)
        ++counts.flagged_subapertures;
      else if (!finite)
        ++counts.nonfinite_subapertures;
      else if (outlier)
        ++counts.outlier_subapertures;
      keep[v] = (finite && !flagged && !outlier) ? 1 : 0;
      kept += keep[v];
      out[s] = keep[v] ? in[s] : T(0);
      out[nv + s] = keep[v] ? in[nv + s] : T(0);
      flag_next_[v] = 0;
    }
    if (whole && nv > 0) counts.flagged_wfs = 1;
    counts.kept = kept;
    all_kept[w] = kept == nv ? 1 : 0;
  }
  Counts total;
  for (const Counts& c : wfs_counts_) {
    total.nonfinite_subapertures += c.nonfinite_subapertures;
    total.flagged_subapertures += c.flagged_subapertures;
    total.flagged_wfs += c.flagged_wfs;
    total.outlier_subapertures += c.outlier_subapertures;
    total.kept += c.kept;
  }
  return total;
}

template <class T>
void SlopeHistory<T>::drop_newest() noexcept {
  if (pushed_ == start_) return;
  std::fill_n(slopes_.begin() + std::ptrdiff_t(slot(0)) * frame_slopes_, frame_slopes_, T(0));
  std::fill_n(keep_.begin() + std::ptrdiff_t(slot(0)) * n_valid(), n_valid(), 0);
  std::fill_n(all_kept_.begin() + std::ptrdiff_t(slot(0)) * std::ptrdiff_t(n_valid_wfs_.size()),
              n_valid_wfs_.size(), 0);
}

template <class T>
void SlopeHistory<T>::reset() noexcept {
  start_ = pushed_;
  std::fill(slopes_.begin(), slopes_.end(), T(0));
  std::fill(keep_.begin(), keep_.end(), 0);
  std::fill(all_kept_.begin(), all_kept_.end(), 0);
}

template class SlopeHistory<float>;
template class SlopeHistory<double>;

}  // namespace tomo
