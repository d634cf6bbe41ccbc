#include "operators/forward_model.hpp"

#include <omp.h>

#include <algorithm>

namespace tomo {

template <class T>
ForwardModel<T>::BeamBuffers::BeamBuffers(const ForwardModel& m)
    : split(Vec<T>::Zero(m.layer_size(m.layer_by_size(m.n_layers() - 1)))) {
  for (int b = 0; b < m.n_beams(); ++b) {
    nodes.emplace_back(Vec<T>::Zero(m.ray(b).rows()));
    slopes.emplace_back(Vec<T>::Zero(m.gradient(m.beam_wfs(b)).rows()));
  }
}

template <class T>
ForwardModel<T>::ForwardModel(const SystemGeometry& g, int threads)
    : threads_(threads > 0 ? threads : omp_get_max_threads()),
      n_layers_(g.n_layers()),
      n_offsets_(g.n_offsets()),
      n_unknowns_(g.n_unknowns()),
      n_slopes_(g.n_slopes()) {
  for (int l = 0; l < n_layers_; ++l) layer_offset_.push_back(g.layer_offset(l));
  for (int l = 0; l < n_layers_; ++l) layer_order_.push_back(l);
  std::stable_sort(layer_order_.begin(), layer_order_.end(),
                   [this](int a, int b) { return layer_size(a) > layer_size(b); });
  for (const Wfs& w : g.wfs()) gradients_.emplace_back(w, g.oversampling());
  for (int k = 0; k < n_offsets_; ++k) {
    for (int w = 0; w < g.n_wfs(); ++w) {
      const Grid nodes = g.wfs()[w].nodes(g.oversampling());
      beams_.push_back(Beam{w, k, k * n_slopes_ + g.wfs_slope_offset(w),
                            RayTrace<T>(g, nodes, g.wfs()[w].star, g.offset_s(k))});
    }
  }
  scratch_ = std::make_unique<BeamBuffers>(*this);
}

template <class T>
void ForwardModel<T>::apply(ConstVecView<T> x, VecView<T> slopes) const noexcept {
  const int nb = n_beams();
  BeamBuffers& buf = *scratch_;
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int b = 0; b < nb; ++b) {
    const Beam& beam = beams_[b];
    T* nodes = buf.nodes[b].data();
    buf.nodes[b].setZero();
    for (int l = 0; l < n_layers_; ++l) beam.ray.add_layer(l, x.data() + layer_offset_[l], nodes);
    gradients_[beam.wfs].apply(nodes, slopes.data() + beam.slope_offset);
  }
}

template <class T>
void ForwardModel<T>::gather_layer(int l, const BeamBuffers& buf, const FrameWeights<T>* weights,
                                   T* out_layer, int b0, int b1) const noexcept {
  for (int b = b0; b < (b1 < 0 ? n_beams() : b1); ++b)
    if (weights == nullptr || weights->active(b))
      beams_[b].ray.add_layer_adjoint(l, buf.nodes[b].data(), out_layer);
}

template <class T>
void ForwardModel<T>::apply_adjoint(ConstVecView<T> slopes, VecView<T> x) const noexcept {
  const int nb = n_beams();
  BeamBuffers& buf = *scratch_;
#pragma omp parallel num_threads(threads_)
  {
#pragma omp for schedule(static)
    for (int b = 0; b < nb; ++b) {
      buf.nodes[b].setZero();  // the plain adjoint M^T: every beam contributes
      gradients_[beams_[b].wfs].add_adjoint(slopes.data() + beams_[b].slope_offset,
                                            buf.nodes[b].data());
    }
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < n_layers_; ++i) {
      const int l = layer_by_size(i);
      const Index n = layer_size(l);
      x.segment(layer_offset_[l], n).setZero();
      gather_layer(l, buf, nullptr, x.data() + layer_offset_[l]);
    }
  }
}

template <class T>
void ForwardModel<T>::beam_weighted_adjoint(int b, const T* s_b, const NoiseWeight<T>& w,
                                            bool active, BeamBuffers& buf) const noexcept {
  const Beam& beam = beams_[b];
  buf.nodes[b].setZero();
  if (!active) return;
  w.apply(s_b, buf.slopes[b].data());
  gradients_[beam.wfs].add_adjoint(buf.slopes[b].data(), buf.nodes[b].data());
}

template <class T>
void ForwardModel<T>::beam_normal(int b, const T* x, const NoiseWeight<T>& w, bool active,
                                  BeamBuffers& buf) const noexcept {
  const Beam& beam = beams_[b];
  T* nodes = buf.nodes[b].data();
  T* s = buf.slopes[b].data();
  buf.nodes[b].setZero();
  if (!active) return;
  for (int l = 0; l < n_layers_; ++l) beam.ray.add_layer(l, x + layer_offset_[l], nodes);
  gradients_[beam.wfs].apply(nodes, s);
  w.apply(s, s);
  buf.nodes[b].setZero();
  gradients_[beam.wfs].add_adjoint(s, nodes);
}

template class ForwardModel<float>;
template class ForwardModel<double>;

}  // namespace tomo
