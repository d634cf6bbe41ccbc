#include "engine/warm_start.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "operators/ray_trace.hpp"

namespace tomo {

const char* to_string(WarmStart w) {
  switch (w) {
    case WarmStart::kNone: return "cold";
    case WarmStart::kPrevious: return "previous";
    case WarmStart::kAdvected: return "advected";
  }
  return "unknown";
}

std::optional<WarmStart> parse_warm_start(std::string_view name) {
  for (WarmStart w : {WarmStart::kNone, WarmStart::kPrevious, WarmStart::kAdvected})
    if (name == to_string(w)) return w;
  return std::nullopt;
}

std::vector<unsigned char> seen_by_wfs(const SystemGeometry& g) {
  Vec<double> cover = Vec<double>::Zero(g.n_unknowns());
  Vec<double> c(g.n_unknowns());
  const int os = g.oversampling();
  for (int k = 0; k < g.n_offsets(); ++k)
    for (const Wfs& w : g.wfs()) {
      // The nodes of the valid subapertures (corners and, for os > 1, the inner nodes).
      const Grid nodes = w.nodes(os);
      Vec<double> used = Vec<double>::Zero(nodes.size());
      for (const int s : w.valid_index) {
        const int si = s % w.n_subap, sj = s / w.n_subap;
        for (int j = sj * os; j <= (sj + 1) * os; ++j)
          for (int i = si * os; i <= (si + 1) * os; ++i) used[Index(j) * nodes.nx + i] = 1;
      }
      RayTrace<double>(g, nodes, w.star, g.offset_s(k)).apply_adjoint(used, c);
      cover += c;
    }
  std::vector<unsigned char> seen(std::size_t(g.n_unknowns()));
  for (Index i = 0; i < g.n_unknowns(); ++i) seen[std::size_t(i)] = cover[i] > 0 ? 1 : 0;
  return seen;
}

template <class T>
Advection<T>::Advection(const SystemGeometry& g, std::vector<unsigned char> seen)
    : seen_(std::move(seen)) {
  if (!seen_.empty() && Index(seen_.size()) != g.n_unknowns())
    throw std::invalid_argument("Advection: seen has " + std::to_string(seen_.size()) +
                                " flags, expected one per unknown (" +
                                std::to_string(g.n_unknowns()) + ")");
  const double dt = 1.0 / g.frame_rate_hz();
  for (int l = 0; l < g.n_layers(); ++l) {
    LayerShift s;
    s.grid = g.grids()[l];
    s.offset = g.layer_offset(l);
    s.ux = -g.layers()[l].wind_x_ms * dt / s.grid.dx;
    s.uy = -g.layers()[l].wind_y_ms * dt / s.grid.dx;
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
    if (!seen_.empty()) {
      const unsigned char* m = seen_.data() + s.offset;
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const Index d = Index(j) * nx + i;
          const int is = i + di, js = j + dj;
          const bool inside = is >= 0 && is < nx && js >= 0 && js < ny;
          const Index sidx = inside ? Index(js) * nx + is : 0;
          dst[d] = (m[d] && inside && m[sidx]) ? src[sidx] : src[d];
        }
      continue;
    }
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

template <class T>
WarmStarter<T>::WarmStarter(const SystemGeometry& g, WarmStart kind) : kind_(kind) {
  if (kind != WarmStart::kAdvected) return;
  advection_.emplace(g, seen_by_wfs(g));
  step_ = Vec<T>::Zero(g.n_unknowns());
  a_step_ = Vec<T>::Zero(g.n_unknowns());
}

template <class T>
void WarmStarter<T>::reset() noexcept {
  if (advection_) advection_->reset();
}

template <class T>
bool WarmStarter<T>::prepare(const NormalOperator<T>& a, const Vec<T>& b, const Vec<T>& x,
                             Vec<T>& start, PcgWorkspace<T>& ws) noexcept {
  switch (kind_) {
    case WarmStart::kNone: start.setZero(); return false;
    case WarmStart::kPrevious: return false;
    case WarmStart::kAdvected: break;
  }
  advection_->apply(x.data(), start.data());
  step_ = start - x;
  a.apply(x, ws.q);
  ws.r = b - ws.q;  // r = b - A x
  a.apply(step_, a_step_);
  const double curvature = static_cast<double>(step_.dot(a_step_));
  const double slope = static_cast<double>(step_.dot(ws.r));
  const double beta =
      curvature > 0 && std::isfinite(slope) ? std::clamp(slope / curvature, 0.0, 1.0) : 0.0;
  start = x + T(beta) * step_;
  ws.r -= T(beta) * a_step_;
  return true;
}

template class WarmStarter<float>;
template class WarmStarter<double>;
template class Advection<float>;
template class Advection<double>;

}  // namespace tomo
