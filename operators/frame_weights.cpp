#include "operators/frame_weights.hpp"

namespace tomo {

template <class T>
FrameWeights<T>::FrameWeights(const SystemGeometry& g) {
  for (int k = 0; k < g.n_offsets(); ++k)
    for (const Wfs& w : g.wfs()) {
      weights_.emplace_back(w);
      active_.push_back(1);
      unmasked_.push_back(0);
    }
}

template class FrameWeights<float>;
template class FrameWeights<double>;

}  // namespace tomo
