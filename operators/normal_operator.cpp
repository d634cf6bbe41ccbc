#include "operators/normal_operator.hpp"

namespace tomo {

template <class T>
NormalOperator<T>::NormalOperator(const SystemGeometry& g, int threads)
    : model_(g, threads), reg_(g), tmp_(Vec<T>::Zero(g.n_unknowns())) {
  for (int l = 0; l < g.n_layers(); ++l)
    eps_.push_back(static_cast<T>(g.epsilon * reg_.alpha(l) * reg_.alpha(l)));
}

template <class T>
void NormalOperator<T>::apply(ConstVecView<T> x, VecView<T> out) const noexcept {
  const int nl = model_.n_layers();
#pragma omp parallel num_threads(model_.threads())
  {
    model_.beams_forward_weighted(x.data());
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < nl; ++i) {
      const int l = model_.layer_by_size(i);
      const Index off = model_.layer_offset(l);
      const Index n = model_.layer_size(l);
      T* o = out.data() + off;
      T* t = tmp_.data() + off;
      reg_.apply_layer(l, x.data() + off, t);  // t = L x
      reg_.apply_layer(l, t, o);               // o = L^T L x  (L is symmetric)
      const T eps = eps_[l];
      const T* xl = x.data() + off;
      for (Index k = 0; k < n; ++k) o[k] += eps * xl[k];
      model_.gather_layer(l, o);               // o += sum_b H_bl^T G^T C^-1 G H_b x
    }
  }
}

template class NormalOperator<float>;
template class NormalOperator<double>;

}  // namespace tomo
