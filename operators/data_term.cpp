#include "operators/data_term.hpp"

#include <stdexcept>
#include <string>

namespace tomo {

template <class T>
DataTerm<T>::DataTerm(const SystemGeometry& g, const FrameWeights<T>& weights, int threads)
    : model_(g, threads),
      weights_(&weights),
      buffers_(std::make_unique<typename ForwardModel<T>::BeamBuffers>(model_)) {
  if (weights.n_beams() != model_.n_beams())
    throw std::invalid_argument("DataTerm: weights for " + std::to_string(weights.n_beams()) +
                                " beams, expected " + std::to_string(model_.n_beams()));
}

template <class T>
template <class SlopesOf>
void DataTerm<T>::rhs_with(SlopesOf&& slopes_of, VecView<T> b) const noexcept {
  const int nb = model_.n_beams();
  auto& buf = *buffers_;
#pragma omp parallel num_threads(model_.threads())
  {
#pragma omp for schedule(static, 1)
    for (int k = 0; k < nb; ++k)
      model_.beam_weighted_adjoint(k, slopes_of(k), weights_->weight(k), weights_->active(k), buf);
    layer_phase(b.data(), [](int, T* out_l, Index n) { std::fill(out_l, out_l + n, T(0)); });
  }
}

template <class T>
void DataTerm<T>::rhs(ConstVecView<T> slopes, VecView<T> b) const noexcept {
  rhs_with([&](int k) { return slopes.data() + model_.beam_slope_offset(k); }, b);
}

template <class T>
void DataTerm<T>::rhs(const T* const* beam_slopes, VecView<T> b) const noexcept {
  rhs_with([&](int k) { return beam_slopes[k]; }, b);
}

template class DataTerm<float>;
template class DataTerm<double>;

}  // namespace tomo
