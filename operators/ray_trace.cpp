#include "operators/ray_trace.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tomo {

namespace {

// Interpolation table along one axis: node coordinates c0 + i*dc (i < n) mapped by
// p = c*scale + shift onto a grid axis starting at g0 with spacing dg and ng nodes.
template <class Axis>
Axis make_axis(double c0, double dc, int n, double scale, double shift, double g0, double dg,
               int ng, int layer) {
  const auto leaves = [&](double u) {
    std::ostringstream s;
    s << "ray footprint leaves the grid of layer " << layer << " (grid coordinate " << u
      << ", grid has " << ng << " nodes)";
    throw std::invalid_argument(s.str());
  };
  Axis a;
  a.i0.resize(n);
  a.w0.resize(n);
  a.w1.resize(n);
  for (int i = 0; i < n; ++i) {
    const double u = ((c0 + i * dc) * scale + shift - g0) / dg;
    if (!(u >= 0.0 && u <= double(ng - 1) + 1e-9)) leaves(u);  // before u is an index
    int i0 = static_cast<int>(std::floor(u));
    double w = u - i0;
    if (i0 == ng - 1 && w < 1e-9) {  // exactly on the last node: use the cell below it
      i0 = ng - 2;
      w = 1.0;
    }
    if (i0 < 0 || i0 + 1 > ng - 1) leaves(u);
    a.i0[i] = i0;
    a.w1[i] = static_cast<typename decltype(a.w1)::value_type>(w);
    a.w0[i] = static_cast<typename decltype(a.w0)::value_type>(1.0 - w);
  }
  return a;
}

}  // namespace

template <class T>
RayTrace<T>::RayTrace(const SystemGeometry& g, const Grid& nodes, const GuideStar& star,
                      double tau_s)
    : nodes_(nodes), n_unknowns_(g.n_unknowns()) {
  for (int l = 0; l < g.n_layers(); ++l) {
    const Layer& layer = g.layers()[l];
    const Grid& grid = g.grids()[l];
    const double h = layer.altitude_m;
    const double cone = star.cone(h);
    LayerTable t;
    t.x = make_axis<Axis>(nodes.x0, nodes.dx, nodes.nx, cone,
                          h * star.direction.x_rad + layer.wind_x_ms * tau_s, grid.x0, grid.dx,
                          grid.nx, l);
    t.y = make_axis<Axis>(nodes.y0, nodes.dx, nodes.ny, cone,
                          h * star.direction.y_rad + layer.wind_y_ms * tau_s, grid.y0, grid.dx,
                          grid.ny, l);
    t.nx = grid.nx;
    t.offset = g.layer_offset(l);
    t.c0 = t.x.i0.front();
    t.span = t.x.i0.back() + 2 - t.c0;
    t.unit_step = true;
    for (int i = 0; i < nodes.nx; ++i)
      t.unit_step = t.unit_step && t.x.i0[i] == t.c0 + i &&
                    std::abs(double(t.x.w1[i]) - double(t.x.w1[0])) < 1e-9;
    if (t.unit_step) {  // one weight pair for the whole row, so the fast path is this table
      std::fill(t.x.w0.begin(), t.x.w0.end(), t.x.w0[0]);
      std::fill(t.x.w1.begin(), t.x.w1.end(), t.x.w1[0]);
    }
    layers_.push_back(std::move(t));
  }
}

template <class T>
void RayTrace<T>::add_layer_rows(int l, const T* layer, T* nodes, int j0, int j1) const noexcept {
  const LayerTable& t = layers_[l];
  const int nnx = nodes_.nx;
  const int* ix = t.x.i0.data();
  const T* wx0 = t.x.w0.data();
  const T* wx1 = t.x.w1.data();
  const bool buffered = t.span <= kMaxSpan;
  T row[kMaxSpan];
  for (int j = j0; j < j1; ++j) {
    const T wy0 = t.y.w0[j];
    const T wy1 = t.y.w1[j];
    const T* r0 = layer + Index(t.y.i0[j]) * t.nx;
    const T* r1 = r0 + t.nx;
    T* out = nodes + Index(j) * nnx;
    if (!buffered) {
      // out(i) += wy0 (wx0 r0[a] + wx1 r0[a+1]) + wy1 (wx0 r1[a] + wx1 r1[a+1])
      for (int i = 0; i < nnx; ++i) {
        const int a = ix[i];
        out[i] += wy0 * (wx0[i] * r0[a] + wx1[i] * r0[a + 1]) +
                  wy1 * (wx0[i] * r1[a] + wx1[i] * r1[a + 1]);
      }
      continue;
    }
    // row(c) = wy0 r0[c0 + c] + wy1 r1[c0 + c], then out(i) += wx0 row(a) + wx1 row(a + 1)
    for (int c = 0; c < t.span; ++c) row[c] = wy0 * r0[t.c0 + c] + wy1 * r1[t.c0 + c];
    if (t.unit_step) {
      const T u0 = wx0[0], u1 = wx1[0];
      for (int i = 0; i < nnx; ++i) out[i] += u0 * row[i] + u1 * row[i + 1];
    } else {
      for (int i = 0; i < nnx; ++i) {
        const int a = ix[i] - t.c0;
        out[i] += wx0[i] * row[a] + wx1[i] * row[a + 1];
      }
    }
  }
}

template <class T>
void RayTrace<T>::add_layer_adjoint(int l, const T* nodes, T* layer) const noexcept {
  const LayerTable& t = layers_[l];
  const int nnx = nodes_.nx;
  const int* ix = t.x.i0.data();
  const T* wx0 = t.x.w0.data();
  const T* wx1 = t.x.w1.data();
  const bool buffered = t.span <= kMaxSpan;
  T row[kMaxSpan];
  for (int j = 0; j < nodes_.ny; ++j) {
    const T wy0 = t.y.w0[j];
    const T wy1 = t.y.w1[j];
    T* r0 = layer + Index(t.y.i0[j]) * t.nx;
    T* r1 = r0 + t.nx;
    const T* in = nodes + Index(j) * nnx;
    if (!buffered) {
      // The transpose of add_layer: scatter each node value to its four grid neighbours.
      for (int i = 0; i < nnx; ++i) {
        const int a = ix[i];
        const T v0 = wy0 * in[i];
        const T v1 = wy1 * in[i];
        r0[a] += wx0[i] * v0;
        r0[a + 1] += wx1[i] * v0;
        r1[a] += wx0[i] * v1;
        r1[a + 1] += wx1[i] * v1;
      }
      continue;
    }
    // The transpose of the two passes: scatter into the row buffer in x, then spread it on
    // the two grid rows in y.
    std::fill(row, row + t.span, T(0));
    if (t.unit_step) {
      const T u0 = wx0[0], u1 = wx1[0];
      for (int i = 0; i < nnx; ++i) row[i] += u0 * in[i];
      for (int i = 0; i < nnx; ++i) row[i + 1] += u1 * in[i];
    } else {
      for (int i = 0; i < nnx; ++i) {
        const int a = ix[i] - t.c0;
        row[a] += wx0[i] * in[i];
        row[a + 1] += wx1[i] * in[i];
      }
    }
    for (int c = 0; c < t.span; ++c) {
      r0[t.c0 + c] += wy0 * row[c];
      r1[t.c0 + c] += wy1 * row[c];
    }
  }
}

template <class T>
void RayTrace<T>::apply(ConstVecView<T> x, VecView<T> out) const noexcept {
  out.setZero();
  for (int l = 0; l < n_layers(); ++l) add_layer(l, x.data() + layers_[l].offset, out.data());
}

template <class T>
void RayTrace<T>::apply_adjoint(ConstVecView<T> in, VecView<T> x) const noexcept {
  x.setZero();
  for (int l = 0; l < n_layers(); ++l)
    add_layer_adjoint(l, in.data(), x.data() + layers_[l].offset);
}

template class RayTrace<float>;
template class RayTrace<double>;

}  // namespace tomo
