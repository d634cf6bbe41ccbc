#include "engine/warm_start.hpp"

#include <algorithm>
#include <cmath>

namespace tomo {

const char* to_string(WarmStart w) {
  switch (w) {
    case WarmStart::kNone: return "cold";
    case WarmStart::kPrevious: return "previous";
    case WarmStart::kAdvected: return "advected";
  }
  return "unknown";
}

template <class T>
Advection<T>::Advection(const SystemGeometry& g) {
  const double dt = 1.0 / g.frame_rate_hz;
  for (int l = 0; l < g.n_layers(); ++l) {
    LayerShift s;
    s.grid = g.grids[l];
    s.offset = g.layer_offset(l);
    s.ux = -g.layers[l].wind_x_ms * dt / s.grid.dx;
    s.uy = -g.layers[l].wind_y_ms * dt / s.grid.dx;
    layers_.push_back(s);
  }
}

template <class T>
void Advection<T>::reset() noexcept {
  for (LayerShift& s : layers_) s.ax = s.ay = 0.0;
}

template <class T>
void Advection<T>::apply(const T* in, T* out) noexcept {
  for (LayerShift& s : layers_) {
    s.ax += s.ux;
    s.ay += s.uy;
    const int di = static_cast<int>(std::lround(s.ax));
    const int dj = static_cast<int>(std::lround(s.ay));
    s.ax -= di;
    s.ay -= dj;
    // out(i, j) = in(i + di, j + dj), zero outside.
    const int nx = s.grid.nx, ny = s.grid.ny;
    const T* src = in + s.offset;
    T* dst = out + s.offset;
    for (int j = 0; j < ny; ++j) {
      T* row = dst + Index(j) * nx;
      const int js = j + dj;
      if (js < 0 || js >= ny) {
        std::fill(row, row + nx, T(0));
        continue;
      }
      for (int i = 0; i < nx; ++i) {
        const int is = i + di;
        row[i] = (is < 0 || is >= nx) ? T(0) : src[Index(js) * nx + is];
      }
    }
  }
}

template class Advection<float>;
template class Advection<double>;

}  // namespace tomo
