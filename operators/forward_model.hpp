// The stacked measurement model M: layers x -> slopes of every WFS at every time offset,
//
//   M x = [ G_w H_w^tau x ]  for tau in offsets (outer), w in WFS (inner),
//
// so the stacked slope vector holds frame t - tau_0 (= now) first, then t - tau_1, ...; within a
// frame WFS after WFS, each with its x slopes then its y slopes. A (w, tau) pair is a "beam".
//
// The noise weights C^-1, which change from frame to frame, are not part of the model: the
// weighted products M^T C^-1 M and M^T C^-1 s take them from a FrameWeights (data_term.hpp).
//
// Parallel work: the forward pass runs beams in parallel (each beam reads all layers and
// writes its own nodes); the adjoint runs layers in parallel (each layer gathers the
// contributions of all beams in a fixed order), so there are no write conflicts and the
// result does not depend on the thread count.
#pragma once

#include <memory>
#include <vector>

#include "core/geometry.hpp"
#include "operators/frame_weights.hpp"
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

  // M x and M^T s, every beam (weights play no part). They use the model's own scratch, so
  // one model is not applied from two threads at once.
  void apply(ConstVecView<T> x, VecView<T> slopes) const noexcept;
  void apply_adjoint(ConstVecView<T> slopes, VecView<T> x) const noexcept;

  [[nodiscard]] int beam_wfs(int beam) const { return beams_[beam].wfs; }
  [[nodiscard]] int beam_offset(int beam) const { return beams_[beam].offset; }
  [[nodiscard]] Index beam_slope_offset(int beam) const { return beams_[beam].slope_offset; }
  [[nodiscard]] const RayTrace<T>& ray(int beam) const { return beams_[beam].ray; }
  [[nodiscard]] const ShGradient<T>& gradient(int w) const { return gradients_[w]; }

  // The per-beam pieces of the weighted products, for drivers that run the beams in parallel
  // and then the layers (DataTerm). Each beam writes its own buffers only.
  struct BeamBuffers {
    explicit BeamBuffers(const ForwardModel& m);
    std::vector<Vec<T>> nodes;   // per beam, the aperture-plane nodes
    std::vector<Vec<T>> slopes;  // per beam, its slopes
    Vec<T> split;                // the smallest layer's size: a part of its gather (DataTerm)
  };
  // nodes_b = G^T W_b G H_b x for beam b (x the stacked layers); zero if `active` is false.
  void beam_normal(int b, const T* x, const NoiseWeight<T>& w, bool active,
                   BeamBuffers& buf) const noexcept;
  // nodes_b = G^T W_b s_b (s_b beam b's slopes, not read if `active` is false: then zero).
  void beam_weighted_adjoint(int b, const T* s_b, const NoiseWeight<T>& w, bool active,
                             BeamBuffers& buf) const noexcept;
  // out_l += sum over the beams b0 <= b < b1 (b1 < 0: every beam from b0; the active ones of
  // `weights`, every one if it is null) of H_bl^T nodes_b, in beam order.
  void gather_layer(int l, const BeamBuffers& buf, const FrameWeights<T>* weights, T* out_layer,
                    int b0 = 0, int b1 = -1) const noexcept;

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
  // Scratch of apply and apply_adjoint only (sized once; the weighted products take theirs
  // from the caller).
  mutable std::unique_ptr<BeamBuffers> scratch_;
};

}  // namespace tomo
