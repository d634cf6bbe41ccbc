#include "operators/forward_model.hpp"

#include <omp.h>

#include <algorithm>

namespace tomo {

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
  for (const Wfs& w : g.wfs) gradients_.emplace_back(w, g.oversampling);
  for (int k = 0; k < n_offsets_; ++k) {
    for (int w = 0; w < g.n_wfs(); ++w) {
      const Grid nodes = g.wfs[w].nodes(g.oversampling);
      beams_.push_back(Beam{w, k, k * n_slopes_ + g.wfs_slope_offset(w),
                            RayTrace<T>(g, nodes, g.wfs[w].star, g.offset_s(k))});
      weights_.emplace_back(g.wfs[w]);
      active_.push_back(1);
      nodes_.emplace_back(Vec<T>::Zero(nodes.size()));
      slopes_.emplace_back(Vec<T>::Zero(g.wfs[w].n_slopes()));
    }
  }
}

template <class T>
void ForwardModel<T>::apply(ConstVecView<T> x, VecView<T> slopes) const noexcept {
  const int nb = n_beams();
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int b = 0; b < nb; ++b) {
    const Beam& beam = beams_[b];
    T* nodes = nodes_[b].data();
    nodes_[b].setZero();
    for (int l = 0; l < n_layers_; ++l) beam.ray.add_layer(l, x.data() + layer_offset_[l], nodes);
    gradients_[beam.wfs].apply(nodes, slopes.data() + beam.slope_offset);
  }
}

template <class T>
void ForwardModel<T>::gather_layer(int l, T* out_layer, bool active_only) const noexcept {
  for (int b = 0; b < n_beams(); ++b)
    if (!active_only || active_[b]) beams_[b].ray.add_layer_adjoint(l, nodes_[b].data(), out_layer);
}

template <class T>
void ForwardModel<T>::apply_adjoint(ConstVecView<T> slopes, VecView<T> x) const noexcept {
  const int nb = n_beams();
#pragma omp parallel num_threads(threads_)
  {
#pragma omp for schedule(static)
    for (int b = 0; b < nb; ++b) {
      nodes_[b].setZero();  // the plain adjoint M^T ignores activity: every beam contributes
      gradients_[beams_[b].wfs].add_adjoint(slopes.data() + beams_[b].slope_offset,
                                            nodes_[b].data());
    }
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < n_layers_; ++i) {
      const int l = layer_by_size(i);
      const Index n = layer_size(l);
      x.segment(layer_offset_[l], n).setZero();
      gather_layer(l, x.data() + layer_offset_[l], false);
    }
  }
}

template <class T>
void ForwardModel<T>::weighted_adjoint(ConstVecView<T> slopes, VecView<T> b) const noexcept {
  const int nb = n_beams();
#pragma omp parallel num_threads(threads_)
  {
#pragma omp for schedule(static)
    for (int k = 0; k < nb; ++k) {
      const Beam& beam = beams_[k];
      nodes_[k].setZero();
      if (!active_[k]) continue;
      weights_[k].apply(slopes.data() + beam.slope_offset, slopes_[k].data());
      gradients_[beam.wfs].add_adjoint(slopes_[k].data(), nodes_[k].data());
    }
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < n_layers_; ++i) {
      const int l = layer_by_size(i);
      const Index n = layer_size(l);
      b.segment(layer_offset_[l], n).setZero();
      gather_layer(l, b.data() + layer_offset_[l]);
    }
  }
}

template <class T>
void ForwardModel<T>::beams_forward_weighted(const T* x) const noexcept {
  // Called from inside a parallel region: the loop is shared by the team.
  const int nb = n_beams();
#pragma omp for schedule(static)
  for (int k = 0; k < nb; ++k) {
    const Beam& beam = beams_[k];
    T* nodes = nodes_[k].data();
    T* s = slopes_[k].data();
    nodes_[k].setZero();
    if (!active_[k]) continue;
    for (int l = 0; l < n_layers_; ++l) beam.ray.add_layer(l, x + layer_offset_[l], nodes);
    gradients_[beam.wfs].apply(nodes, s);
    weights_[k].apply(s, s);
    nodes_[k].setZero();
    gradients_[beam.wfs].add_adjoint(s, nodes);
  }
}

template <class T>
void ForwardModel<T>::apply_normal(const T* x, T* out) const noexcept {
#pragma omp parallel num_threads(threads_)
  {
    beams_forward_weighted(x);
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i < n_layers_; ++i) {
      const int l = layer_by_size(i);
      const Index n = layer_size(l);
      std::fill(out + layer_offset_[l], out + layer_offset_[l] + n, T(0));
      gather_layer(l, out + layer_offset_[l]);
    }
  }
}

template class ForwardModel<float>;
template class ForwardModel<double>;

}  // namespace tomo
