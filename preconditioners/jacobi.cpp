#include "preconditioners/jacobi.hpp"

namespace tomo {

template <class T>
Vec<T> probe_diagonal(const SystemGeometry& g, const NormalOperator<T>& a) {
  const int period = g.oversampling + 3;
  Vec<T> diag = Vec<T>::Zero(a.rows());
  Vec<T> probe(a.rows()), out(a.rows());
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids[l];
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
void JacobiPreconditioner<T>::update(const SystemGeometry& g, const NormalOperator<T>& a) {
  diag_ = probe_diagonal(g, a);
  inv_diag_ = diag_.cwiseInverse();
}

template class JacobiPreconditioner<float>;
template class JacobiPreconditioner<double>;
template Vec<float> probe_diagonal(const SystemGeometry&, const NormalOperator<float>&);
template Vec<double> probe_diagonal(const SystemGeometry&, const NormalOperator<double>&);

}  // namespace tomo
