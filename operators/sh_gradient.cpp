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
  if (os_ > 1) {
    const double scale = 0.5 * os_ / wfs.pitch_m;  // 1 / (2h)
    for (double a : gradient_cell_weights(wfs, os_)) cell_.push_back(static_cast<T>(a * scale));
  }
  if (cell_.empty()) {
    for (Index s = 0; s < Index(corner_.size()); ++s) {
      const Index c = corner_[std::size_t(s)];
      if (!runs_.empty() && runs_.back().first + runs_.back().length == s &&
          runs_.back().corner + runs_.back().length * os_ == c)
        ++runs_.back().length;
      else
        runs_.push_back({c, s, 1});
    }
  }
}

template <class T>
void ShGradient<T>::apply(const T* phase, T* slopes) const noexcept {
  const Index nv = Index(corner_.size());
  const Index os = os_;
  if (!cell_.empty()) {
    for (Index s = 0; s < nv; ++s) {
      const T* c = cell_.data() + s * os * os;
      T sx = 0, sy = 0;
      for (Index b = 0; b < os; ++b) {
        const T* p = phase + corner_[s] + b * side_;
        for (Index a = 0; a < os; ++a) {
          const T d1 = p[a + side_ + 1] - p[a];  // p11 - p00
          const T d2 = p[a + 1] - p[a + side_];  // p10 - p01
          sx += c[b * os + a] * (d1 + d2);
          sy += c[b * os + a] * (d1 - d2);
        }
      }
      slopes[s] = sx;
      slopes[nv + s] = sy;
    }
    return;
  }
  if (os_ == 1) {
    // sx = (p10 + p11 - p00 - p01) / (2d), sy = (p01 + p11 - p00 - p10) / (2d).
    const T h = inv_pitch_ / 2;
    for (const Run& run : runs_) {
      const T* r0 = phase + run.corner;
      const T* r1 = r0 + side_;
      T* sx = slopes + run.first;
      T* sy = slopes + nv + run.first;
      for (Index k = 0; k < run.length; ++k) {
        sx[k] = h * ((r0[k + 1] - r0[k]) + (r1[k + 1] - r1[k]));
        sy[k] = h * ((r1[k] - r0[k]) + (r1[k + 1] - r0[k + 1]));
      }
    }
    return;
  }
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
  if (!cell_.empty()) {
    for (Index s = 0; s < nv; ++s) {
      const T* c = cell_.data() + s * os * os;
      const T gx = slopes[s], gy = slopes[nv + s];
      for (Index b = 0; b < os; ++b) {
        T* p = phase + corner_[s] + b * side_;
        for (Index a = 0; a < os; ++a) {
          const T d1 = c[b * os + a] * (gx + gy);  // weight of p11 - p00
          const T d2 = c[b * os + a] * (gx - gy);  // weight of p10 - p01
          p[a + side_ + 1] += d1;
          p[a] -= d1;
          p[a + 1] += d2;
          p[a + side_] -= d2;
        }
      }
    }
    return;
  }
  if (os_ > 1) {
    add_adjoint_runs(slopes, phase);
    return;
  }
  // With a = h (gx + gy), b = h (gx - gy) of each subaperture, node k of a run's lower row
  // gets b[k-1] - a[k], of its upper row a[k-1] - b[k] (the terms outside the run zero).
  const T h = inv_pitch_ / 2;
  for (const Run& run : runs_) {
    T* r0 = phase + run.corner;
    T* r1 = r0 + side_;
    const T* gx = slopes + run.first;
    const T* gy = slopes + nv + run.first;
    const Index n = run.length;
    r0[0] -= h * (gx[0] + gy[0]);
    r1[0] -= h * (gx[0] - gy[0]);
    for (Index k = 1; k < n; ++k) {
      r0[k] += h * ((gx[k - 1] - gy[k - 1]) - (gx[k] + gy[k]));
      r1[k] += h * ((gx[k - 1] + gy[k - 1]) - (gx[k] - gy[k]));
    }
    r0[n] += h * (gx[n - 1] - gy[n - 1]);
    r1[n] += h * (gx[n - 1] + gy[n - 1]);
  }
}

template <class T>
void ShGradient<T>::add_adjoint_runs(const T* slopes, T* phase) const noexcept {
  // G^T of the edge rule at os > 1, by runs, as a gather: every node the run touches gets its
  // terms from the one or two subapertures it belongs to, so no node is written twice in a
  // loop. Per subaperture m of a run (lower-left node os m of its rows k = 0..os):
  //   sx: row k, columns os m and os m + os: -t_k gx[m], +t_k gx[m];
  //   sy: rows 0 and os, column os m + k: -t_k gy[m], +t_k gy[m].
  const Index nv = Index(corner_.size());
  const Index os = os_;
  const T e = edge_[0] * inv_pitch_;  // t_0 = t_os, times 1/d
  for (const Run& run : runs_) {
    const Index n = run.length;
    const T* gx = slopes + run.first;
    const T* gy = slopes + nv + run.first;
    for (Index k = 0; k <= os; ++k) {
      T* r = phase + run.corner + k * side_;
      const T t = edge_[std::size_t(k)] * inv_pitch_;
      r[0] -= t * gx[0];
      for (Index q = 1; q < n; ++q) r[q * os] += t * (gx[q - 1] - gx[q]);
      r[n * os] += t * gx[n - 1];
    }
    T* bottom = phase + run.corner;
    T* top = bottom + os * side_;
    bottom[0] -= e * gy[0];
    top[0] += e * gy[0];
    for (Index q = 1; q < n; ++q) {
      const T g = e * (gy[q - 1] + gy[q]);
      bottom[q * os] -= g;
      top[q * os] += g;
    }
    bottom[n * os] -= e * gy[n - 1];
    top[n * os] += e * gy[n - 1];
    for (Index k = 1; k < os; ++k) {
      const T t = edge_[std::size_t(k)] * inv_pitch_;
      for (Index m = 0; m < n; ++m) {
        bottom[m * os + k] -= t * gy[m];
        top[m * os + k] += t * gy[m];
      }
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
