#include "engine/warm_start.hpp"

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
    // Source position in grid units: (i, j) - v dt / dx.
    const double ux = -g.layers[l].wind_x_ms * dt / s.grid.dx;
    const double uy = -g.layers[l].wind_y_ms * dt / s.grid.dx;
    s.di = static_cast<int>(std::floor(ux));
    s.dj = static_cast<int>(std::floor(uy));
    s.fx = static_cast<T>(ux - s.di);
    s.fy = static_cast<T>(uy - s.dj);
    layers_.push_back(s);
  }
}

template <class T>
void Advection<T>::apply(const T* in, T* out) const noexcept {
  for (const LayerShift& s : layers_) {
    const int nx = s.grid.nx, ny = s.grid.ny;
    const T* src = in + s.offset;
    T* dst = out + s.offset;
    auto at = [&](int i, int j) -> T {
      return (i < 0 || j < 0 || i >= nx || j >= ny) ? T(0) : src[Index(j) * nx + i];
    };
    const T w00 = (1 - s.fx) * (1 - s.fy), w10 = s.fx * (1 - s.fy), w01 = (1 - s.fx) * s.fy,
            w11 = s.fx * s.fy;
    for (int j = 0; j < ny; ++j) {
      const int j0 = j + s.dj;
      for (int i = 0; i < nx; ++i) {
        const int i0 = i + s.di;
        dst[Index(j) * nx + i] = w00 * at(i0, j0) + w10 * at(i0 + 1, j0) + w01 * at(i0, j0 + 1) +
                                 w11 * at(i0 + 1, j0 + 1);
      }
    }
  }
}

template class Advection<float>;
template class Advection<double>;

}  // namespace tomo
