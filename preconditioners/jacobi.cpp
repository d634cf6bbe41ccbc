#include "preconditioners/jacobi.hpp"

#include <algorithm>
#include <cmath>

namespace tomo {

template <class T>
Vec<T> probe_diagonal(const SystemGeometry& g, const NormalOperator<T>& a) {
  Vec<T> diag = Vec<T>::Zero(a.rows());
  Vec<T> probe(a.rows()), out(a.rows());
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    // A slope spans os aperture intervals, each (pitch/os) cone / dx_l cells of this layer,
    // plus the bilinear cell: colours P apart are never coupled.
    double step = 0;
    for (const Wfs& w : g.wfs())
      step = std::max(step, w.pitch_m / g.oversampling() * w.star.cone(g.layers()[l].altitude_m) /
                                grid.dx);
    const int period = static_cast<int>(std::ceil(g.oversampling() * step - 1e-9)) + 3;
    const Index off = g.layer_offset(l);
    for (int cy = 0; cy < period; ++cy) {
      for (int cx = 0; cx < period; ++cx) {
        probe.setZero();
        for (int j = cy; j < grid.ny; j += period)
          for (int i = cx; i < grid.nx; i += period) probe[off + Index(j) * grid.nx + i] = T(1);
        a.apply(probe, out);
        for (int j = cy; j < grid.ny; j += period)
          for (int i = cx; i < grid.nx; i += period) {
            const Index k = off + Index(j) * grid.nx + i;
            diag[k] = out[k];
          }
      }
    }
  }
  return diag;
}

template <class T>
JacobiPreconditioner<T>::JacobiPreconditioner(const SystemGeometry& g, const NormalOperator<T>& a)
    : diag_(probe_diagonal(g, a)), inv_diag_(diag_.cwiseInverse()) {}

template class JacobiPreconditioner<float>;
template class JacobiPreconditioner<double>;
template Vec<float> probe_diagonal(const SystemGeometry&, const NormalOperator<float>&);
template Vec<double> probe_diagonal(const SystemGeometry&, const NormalOperator<double>&);

}  // namespace tomo
