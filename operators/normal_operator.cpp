#include "operators/normal_operator.hpp"

namespace tomo {
namespace {

// eps_l = epsilon * alpha_l^2 per layer.
template <class T>
std::vector<T> epsilons(const SystemGeometry& g, const Laplacian<T>& reg) {
  std::vector<T> eps;
  for (int l = 0; l < g.n_layers(); ++l)
    eps.push_back(static_cast<T>(g.epsilon() * reg.alpha(l) * reg.alpha(l)));
  return eps;
}

}  // namespace

template <class T>
NormalOperator<T>::NormalOperator(const SystemGeometry& g, const FrameWeights<T>& weights,
                                  int threads)
    : data_(g, weights, threads),
      reg_(g),
      eps_(epsilons(g, reg_)),
      tmp_(std::make_unique<Vec<T>>(Vec<T>::Zero(g.n_unknowns()))) {}

template <class T>
NormalOperator<T>::NormalOperator(const SystemGeometry& g, int threads)
    : own_weights_(std::make_unique<FrameWeights<T>>(g)),
      data_(g, *own_weights_, threads),
      reg_(g),
      eps_(epsilons(g, reg_)),
      tmp_(std::make_unique<Vec<T>>(Vec<T>::Zero(g.n_unknowns()))) {}

template <class T>
void NormalOperator<T>::apply(ConstVecView<T> x, VecView<T> out) const noexcept {
  const T* x0 = x.data();
  T* tmp = tmp_->data();
  data_.apply_fused(x0, out.data(), [&](int l, const T* xl, T* o, Index n) {
    T* t = tmp + (xl - x0);
    reg_.apply_layer(l, xl, t);  // t = L x
    reg_.apply_layer(l, t, o);   // o = L^T L x  (L is symmetric)
    const T eps = eps_[l];
    for (Index k = 0; k < n; ++k) o[k] += eps * xl[k];
  });  // and then o += sum_b H_bl^T G^T C^-1 G H_b x
}

template class NormalOperator<float>;
template class NormalOperator<double>;

}  // namespace tomo
