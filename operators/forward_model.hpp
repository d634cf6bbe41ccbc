// The stacked measurement model M: layers x -> slopes of every WFS at every time offset,
//
//   M x = [ G_w H_w^tau x ]  for tau in offsets (outer), w in WFS (inner),
//
// so the stacked slope vector holds frame t - tau_0 (= now) first, then t - tau_1, ...; within a
// frame WFS after WFS, each with its x slopes then its y slopes. A (w, tau) pair is a "beam".
//
// Parallel work: the forward pass runs beams in parallel (each beam reads all layers and
// writes its own nodes); the adjoint runs layers in parallel (each layer gathers the
// contributions of all beams in a fixed order), so there are no write conflicts and the
// result does not depend on the thread count.
#pragma once

#include <vector>

#include "engine/geometry.hpp"
#include "operators/noise_weight.hpp"
#include "operators/ray_trace.hpp"
#include "operators/sh_gradient.hpp"

namespace tomo {

template <class T>
class ForwardModel {
 public:
  using Scalar = T;
  // threads: OpenMP threads for apply (0: OpenMP's default).
  explicit ForwardModel(const SystemGeometry& g, int threads = 0);

  [[nodiscard]] Index rows() const { return n_slopes_ * n_offsets_; }
  [[nodiscard]] Index cols() const { return n_unknowns_; }
  [[nodiscard]] int n_beams() const { return static_cast<int>(beams_.size()); }
  [[nodiscard]] int n_layers() const { return n_layers_; }
  [[nodiscard]] int threads() const { return threads_; }
  [[nodiscard]] Index frame_slopes() const { return n_slopes_; }  // one frame, all WFS
  [[nodiscard]] Index layer_offset(int l) const { return layer_offset_[l]; }
  [[nodiscard]] Index layer_size(int l) const {
    return (l + 1 < n_layers_ ? layer_offset_[l + 1] : n_unknowns_) - layer_offset_[l];
  }
  // The layers, largest first: the per-layer loops hand them out dynamically in this order,
  // which balances the threads when one high layer holds half of the unknowns (each layer is
  // still computed whole by one thread, so the result does not depend on the thread count).
  [[nodiscard]] int layer_by_size(int i) const { return layer_order_[i]; }

  void apply(ConstVecView<T> x, VecView<T> slopes) const noexcept;
  void apply_adjoint(ConstVecView<T> slopes, VecView<T> x) const noexcept;

  // The weighted normal term: out = M^T C^-1 M x (the data part of A).
  void apply_normal(const T* x, T* out) const noexcept;
  // b = M^T C^-1 s, the right-hand side for the stacked slopes s.
  void weighted_adjoint(ConstVecView<T> slopes, VecView<T> b) const noexcept;

  // The noise weights of one beam (beam = offset * n_wfs + wfs). They start as the WFS's
  // 1/sigma^2; a real-time driver zeroes the blocks of flagged or non-finite subapertures of
  // the frame the beam sees. An inactive beam (a past frame not yet in the history) drops out
  // of A and b entirely.
  [[nodiscard]] NoiseWeight<T>& weight(int beam) { return weights_[beam]; }
  [[nodiscard]] const NoiseWeight<T>& weight(int beam) const { return weights_[beam]; }
  void set_active(int beam, bool active) noexcept { active_[beam] = active ? 1 : 0; }
  [[nodiscard]] bool active(int beam) const { return active_[beam] != 0; }
  [[nodiscard]] int beam_wfs(int beam) const { return beams_[beam].wfs; }
  [[nodiscard]] int beam_offset(int beam) const { return beams_[beam].offset; }
  [[nodiscard]] Index beam_slope_offset(int beam) const { return beams_[beam].slope_offset; }
  [[nodiscard]] const RayTrace<T>& ray(int beam) const { return beams_[beam].ray; }
  [[nodiscard]] const ShGradient<T>& gradient(int w) const { return gradients_[w]; }

  // The beams' per-layer pieces, for drivers that fuse other work into the layer loop.
  void beams_forward_weighted(const T* x) const noexcept;  // nodes_b = G^T W G H_b x
  // out_l += sum over the (active) beams of H_bl^T nodes_b
  void gather_layer(int l, T* out_layer, bool active_only = true) const noexcept;

 private:
  struct Beam {
    int wfs;
    int offset;
    Index slope_offset;  // first slope of the beam in the stacked slope vector
    RayTrace<T> ray;
  };
  int threads_;
  int n_layers_;
  int n_offsets_;
  Index n_unknowns_, n_slopes_;
  std::vector<Index> layer_offset_;
  std::vector<int> layer_order_;
  std::vector<Beam> beams_;
  std::vector<ShGradient<T>> gradients_;
  std::vector<NoiseWeight<T>> weights_;    // per beam
  std::vector<unsigned char> active_;      // per beam
  // Workspace, one node buffer and one slope buffer per beam (sized once).
  mutable std::vector<Vec<T>> nodes_;
  mutable std::vector<Vec<T>> slopes_;
};

}  // namespace tomo
