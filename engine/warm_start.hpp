// Warm starts for the per-frame solve (Lessard et al. 2008).
//
//   kNone:     x0 = 0
//   kPrevious: x0 = the previous frame's solution
//   kAdvected: x0 = the previous solution moved by each layer's wind over one frame:
//              frozen flow phi(X, t + dt) = phi(X - v dt, t), so
//              x0_l(X) = x_l(X - v_l dt), bilinear, zero where X - v_l dt leaves the grid.
#pragma once

#include <vector>

#include "engine/geometry.hpp"

namespace tomo {

enum class WarmStart { kNone, kPrevious, kAdvected };

const char* to_string(WarmStart w);

// The advection of the stacked layers by one frame of wind, on precomputed shifts.
template <class T>
class Advection {
 public:
  explicit Advection(const SystemGeometry& g);
  // out = advected in (out must not alias in). Allocates nothing.
  void apply(const T* in, T* out) const noexcept;

 private:
  struct LayerShift {
    Grid grid;
    Index offset = 0;
    int di = 0, dj = 0;  // integer part of the source displacement -v dt / dx (floor)
    T fx = 0, fy = 0;    // fractional part
  };
  std::vector<LayerShift> layers_;
};

}  // namespace tomo
