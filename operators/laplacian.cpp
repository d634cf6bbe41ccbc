#include "operators/laplacian.hpp"

#include <cmath>

#include "core/turbulence.hpp"

namespace tomo {

double laplacian_scale(double r0_500nm, double fraction, double dx) {
  const double f = laplacian_reference_frequency(dx);
  const double kolmogorov = kolmogorov_psd(f, r0_500nm, fraction);
  const double target = dx * dx / kolmogorov;  // inverse-covariance symbol at f_ref
  const double s = 4.0 * std::sin(kPi * f * dx) * std::sin(kPi * f * dx);
  return std::sqrt(target) / s;  // alpha^2 s^2 = target
}

template <class T>
Laplacian<T>::Laplacian(const SystemGeometry& g) : grids_(g.grids()) {
  for (int l = 0; l < g.n_layers(); ++l) {
    offset_.push_back(g.layer_offset(l));
    alpha_.push_back(laplacian_scale(g.r0_m(), g.layers()[l].cn2_fraction, g.grids()[l].dx));
  }
  n_ = g.n_unknowns();
}

template <class T>
void Laplacian<T>::apply_layer(int l, const T* x, T* out) const noexcept {
  const Grid& g = grids_[l];
  const T a = static_cast<T>(alpha_[l]);
  const int nx = g.nx, ny = g.ny;
  // (D x)_i = sum over the existing neighbours of (x_j - x_i): the general form on the edge
  // nodes, the 5-point stencil (branch-free, vectorised) inside.
  auto edge = [&](int i, int j) {
    const T* row = x + Index(j) * nx;
    T sum = 0;
    if (i > 0) sum += row[i - 1] - row[i];
    if (i + 1 < nx) sum += row[i + 1] - row[i];
    if (j > 0) sum += row[i - nx] - row[i];
    if (j + 1 < ny) sum += row[i + nx] - row[i];
    out[Index(j) * nx + i] = a * sum;
  };
  for (int j = 0; j < ny; ++j) {
    if (j == 0 || j == ny - 1 || nx < 3) {
      for (int i = 0; i < nx; ++i) edge(i, j);
      continue;
    }
    edge(0, j);
    const T* row = x + Index(j) * nx;
    const T* up = row - nx;
    const T* down = row + nx;
    T* o = out + Index(j) * nx;
    for (int i = 1; i < nx - 1; ++i)
      o[i] = a * (row[i - 1] + row[i + 1] + up[i] + down[i] - T(4) * row[i]);
    edge(nx - 1, j);
  }
}

template <class T>
void Laplacian<T>::apply(ConstVecView<T> x, VecView<T> out) const noexcept {
  for (int l = 0; l < static_cast<int>(grids_.size()); ++l)
    apply_layer(l, x.data() + offset_[l], out.data() + offset_[l]);
}

template class Laplacian<float>;
template class Laplacian<double>;

}  // namespace tomo
