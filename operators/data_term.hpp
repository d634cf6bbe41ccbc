// The data term of the normal equations and their right-hand side, for one frame's weights
// (DESIGN.md section 1, paper Eq. 8):
//
//   D x = M^T C^-1 M x,   b = M^T C^-1 s
//
// M the stacked measurement model (forward_model.hpp), C^-1 the weights of the frame
// (frame_weights.hpp, owned by the caller and read at every apply, so a driver that changes
// them between frames changes D and b with them). An inactive beam drops out of both.
//
// One apply is one pass: the beams in parallel (H, G, C^-1, G^T into a node buffer per beam;
// beam b on thread b % threads, as SlopeHistory::push hands out the WFS, so that with an even
// WFS count a thread reads the slopes it stored), then the layers in parallel, largest first
// (each layer gathers H^T of every beam in beam order; the smallest in two halves of the
// beams, layer_phase), so the result does not depend on the thread count. apply_fused lets a
// caller add per-layer work to the layer loop of that pass (NormalOperator adds the
// regulariser there).
#pragma once

#include <algorithm>

#include "operators/forward_model.hpp"
#include "operators/frame_weights.hpp"

namespace tomo {

template <class T>
class DataTerm {
 public:
  using Scalar = T;
  // `weights` must outlive the data term. threads: OpenMP threads (0: OpenMP's default).
  DataTerm(const SystemGeometry& g, const FrameWeights<T>& weights, int threads = 0);

  [[nodiscard]] Index rows() const { return model_.cols(); }
  [[nodiscard]] Index cols() const { return model_.cols(); }
  [[nodiscard]] const ForwardModel<T>& model() const { return model_; }
  [[nodiscard]] const FrameWeights<T>& weights() const { return *weights_; }

  // out = M^T C^-1 M x.
  void apply(ConstVecView<T> x, VecView<T> out) const noexcept {
    apply_fused(x.data(), out.data(), [](int, const T*, T* out_layer, Index n) {
      std::fill(out_layer, out_layer + n, T(0));
    });
  }
  void apply_adjoint(ConstVecView<T> x, VecView<T> out) const noexcept { apply(x, out); }
  // b = M^T C^-1 s for the stacked slopes s (ForwardModel's layout).
  void rhs(ConstVecView<T> slopes, VecView<T> b) const noexcept;
  // The same with beam k's slopes at beam_slopes[k] (n_beams() pointers; an inactive beam's
  // is not read), so a driver need not stack them.
  void rhs(const T* const* beam_slopes, VecView<T> b) const noexcept;

  // out = P x + M^T C^-1 M x in one pass, P block diagonal over the layers:
  // per_layer(l, x_l, out_l, n_l) writes all n_l values of out_l = P_l x_l (it runs on one
  // thread per layer, inside the parallel region), then the data term is added to them.
  template <class PerLayer>
  void apply_fused(const T* x, T* out, PerLayer&& per_layer) const noexcept {
    const int nb = model_.n_beams();
    auto& buf = *buffers_;
#pragma omp parallel num_threads(model_.threads())
    {
#pragma omp for schedule(static, 1)
      for (int b = 0; b < nb; ++b)
        model_.beam_normal(b, x, weights_->weight(b), weights_->active(b), buf);
      layer_phase(out, [&](int l, T* out_l, Index n) {
        per_layer(l, x + model_.layer_offset(l), out_l, n);
      });
    }
  }

 private:
  // The layers' gathers, inside a parallel region after the beams: every layer whole, largest
  // first, on one thread, except the smallest, whose gather is split over the two halves of
  // the beams (two tasks; the second sums into buffers_->split, added to the first after the
  // loop). The layers' gathers cost about the same (every beam's nodes on every layer), so
  // on 2 threads 7 layers go 3.5 and 3.5, not 4 and 3. The split is the same on any thread
  // count, so the result does not depend on it. start(l, out_l, n) writes out_l's first
  // value (P x_l, or zeros) before the gather adds to it.
  template <class Start>
  void layer_phase(T* out, Start&& start) const noexcept {
    const int nl = model_.n_layers(), half = model_.n_beams() / 2;
    auto& buf = *buffers_;
    const int smallest = model_.layer_by_size(nl - 1);
#pragma omp for schedule(dynamic, 1)
    for (int i = 0; i <= nl; ++i) {
      const int l = i < nl ? model_.layer_by_size(i) : smallest;
      const Index n = model_.layer_size(l);
      T* out_l = out + model_.layer_offset(l);
      if (i < nl - 1) {
        start(l, out_l, n);
        model_.gather_layer(l, buf, weights_, out_l);
      } else if (i == nl - 1) {
        start(l, out_l, n);
        model_.gather_layer(l, buf, weights_, out_l, 0, half);
      } else {
        buf.split.setZero();
        model_.gather_layer(l, buf, weights_, buf.split.data(), half);
      }
    }
#pragma omp single
    {
      T* out_l = out + model_.layer_offset(smallest);
      for (Index j = 0; j < buf.split.size(); ++j) out_l[j] += buf.split[j];
    }
  }

  // rhs with beam k's slopes at slopes_of(k).
  template <class SlopesOf>
  void rhs_with(SlopesOf&& slopes_of, VecView<T> b) const noexcept;

  ForwardModel<T> model_;
  const FrameWeights<T>* weights_;
  // Scratch of every apply (one node and one slope buffer per beam, sized once), so one data
  // term is not applied from two threads at once.
  std::unique_ptr<typename ForwardModel<T>::BeamBuffers> buffers_;
};

}  // namespace tomo
