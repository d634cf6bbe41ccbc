#include "operators/sh_gradient.hpp"

namespace tomo {

template <class T>
ShGradient<T>::ShGradient(const Wfs& wfs, int oversampling)
    : os_(oversampling),
      side_(wfs.n_subap * oversampling + 1),
      inv_pitch_(static_cast<T>(1.0 / wfs.pitch_m)) {
  edge_.assign(os_ + 1, static_cast<T>(1.0 / os_));
  edge_.front() = edge_.back() = static_cast<T>(0.5 / os_);
  for (int s : wfs.valid_index) {
    const int i = s % wfs.n_subap;
    const int j = s / wfs.n_subap;
    corner_.push_back(Index(j) * os_ * side_ + Index(i) * os_);
  }
}

template <class T>
void ShGradient<T>::apply(const T* phase, T* slopes) const noexcept {
  const Index nv = Index(corner_.size());
  const Index os = os_;
  for (Index s = 0; s < nv; ++s) {
    const T* p = phase + corner_[s];
    T sx = 0, sy = 0;
    for (Index k = 0; k <= os; ++k) {
      sx += edge_[k] * (p[k * side_ + os] - p[k * side_]);
      sy += edge_[k] * (p[os * side_ + k] - p[k]);
    }
    slopes[s] = sx * inv_pitch_;
    slopes[nv + s] = sy * inv_pitch_;
  }
}

template <class T>
void ShGradient<T>::add_adjoint(const T* slopes, T* phase) const noexcept {
  const Index nv = Index(corner_.size());
  const Index os = os_;
  for (Index s = 0; s < nv; ++s) {
    T* p = phase + corner_[s];
    const T gx = slopes[s] * inv_pitch_;
    const T gy = slopes[nv + s] * inv_pitch_;
    for (Index k = 0; k <= os; ++k) {
      p[k * side_ + os] += edge_[k] * gx;
      p[k * side_] -= edge_[k] * gx;
      p[os * side_ + k] += edge_[k] * gy;
      p[k] -= edge_[k] * gy;
    }
  }
}

template <class T>
void ShGradient<T>::apply(ConstVecView<T> phase, VecView<T> slopes) const noexcept {
  apply(phase.data(), slopes.data());
}

template <class T>
void ShGradient<T>::apply_adjoint(ConstVecView<T> slopes, VecView<T> phase) const noexcept {
  phase.setZero();
  add_adjoint(slopes.data(), phase.data());
}

template class ShGradient<float>;
template class ShGradient<double>;

}  // namespace tomo
