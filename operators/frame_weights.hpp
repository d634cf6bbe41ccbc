// The weights of one frame's measurements: C^-1 of every beam of the stacked model
// (forward_model.hpp; beam = offset * n_wfs + wfs) and whether the beam takes part at all.
//
// They change every frame: a real-time driver zeroes the blocks of the subapertures that are
// flagged, or whose slopes are not finite, in the frame the beam sees, and leaves out the beams
// whose past frame is not yet in the history. So they are a value of their own, owned by the
// driver (the reconstructor keeps the unmasked weights and this frame's) and read by the
// operators that need them (DataTerm, NormalOperator); no operator changes them.
#pragma once

#include <vector>

#include "core/geometry.hpp"
#include "operators/noise_weight.hpp"

namespace tomo {

template <class T>
class FrameWeights {
 public:
  // Every beam active, with its WFS's isotropic weights 1/sigma^2.
  explicit FrameWeights(const SystemGeometry& g);

  [[nodiscard]] int n_beams() const { return static_cast<int>(weights_.size()); }
  [[nodiscard]] const NoiseWeight<T>& weight(int beam) const { return weights_[beam]; }
  // Whoever edits a beam's weights here takes them off assign_masked's short cut.
  [[nodiscard]] NoiseWeight<T>& weight(int beam) {
    unmasked_[beam] = 0;
    return weights_[beam];
  }
  // An inactive beam drops out of A and b entirely.
  [[nodiscard]] bool active(int beam) const { return active_[beam] != 0; }
  // Both setters return whether the beam's part of A changed (a driver that keeps A x
  // between frames must drop it then).
  bool set_active(int beam, bool active) noexcept {
    const unsigned char a = active ? 1 : 0;
    const bool changed = active_[beam] != a;
    active_[beam] = a;
    return changed;
  }
  // Beam `beam` takes base's weights with the blocks of the subapertures whose keep flag is 0
  // zeroed, and is active. `all_kept`: the caller knows every flag is 1; then a beam that
  // holds base's weights unmasked already is left as it is, without a pass over its blocks
  // (the common frame, in which no subaperture is dropped). A driver passes the same `base`
  // at every call.
  bool assign_masked(int beam, const FrameWeights& base, const unsigned char* keep,
                     bool all_kept = false) noexcept {
    if (all_kept && unmasked_[beam] != 0) return set_active(beam, true);
    const bool changed = weights_[beam].assign_masked(base.weights_[beam], keep);
    unmasked_[beam] = all_kept ? 1 : 0;
    return set_active(beam, true) || changed;
  }

 private:
  std::vector<NoiseWeight<T>> weights_;
  std::vector<unsigned char> active_;
  std::vector<unsigned char> unmasked_;  // the beam holds base's weights, none zeroed
};

}  // namespace tomo
