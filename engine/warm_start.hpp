// Warm starts for the per-frame solve (Lessard et al. 2008).
//
//   kNone:     x0 = 0
//   kPrevious: x0 = the previous frame's solution
//   kAdvected: x0 = the previous solution moved by each layer's wind over one frame:
//              frozen flow phi(X, t + dt) = phi(X - v dt, t), so x0_l(X) = x_l(X - v_l dt).
//              The shift is applied in whole grid cells: the displacement -v dt / dx is
//              accumulated frame after frame and the estimate moves by one cell whenever the
//              accumulated displacement passes half a cell. A sub-cell (bilinear) shift every
//              frame would low-pass the estimate by up to |1 - 2 f| per frame at Nyquist
//              (f = v dt / dx, 0.09 for 33 m/s at 800 Hz on 0.46 m cells), which the few
//              iterations per frame then have to undo. Cells shifted in from outside are 0.
//              Only the nodes some WFS sees move, and only when their source is seen too;
//              the others keep their previous value. Nodes no beam sees are set by the
//              regulariser alone, where FDPCG leaves large smooth residues that cost little
//              (its blocks assume every beam sees the whole grid); moving them into the seen
//              region frame after frame makes the warm start diverge (docs/solver.md).
//              The reconstructor then starts from x + beta (S x - x), beta in [0, 1]
//              minimising the energy along the step (never worse than kPrevious in the
//              A-norm; one extra A per frame).
#pragma once

#include <optional>
#include <string_view>
#include <vector>

#include "core/geometry.hpp"
#include "engine/pcg_solver.hpp"
#include "operators/normal_operator.hpp"

namespace tomo {

enum class WarmStart { kNone, kPrevious, kAdvected };

// "cold", "previous", "advected".
const char* to_string(WarmStart w);
// The warm start of a name, or nothing for a name that is none of them.
std::optional<WarmStart> parse_warm_start(std::string_view name);
// The names, for messages and option help.
inline constexpr const char* kWarmStartNames = "cold, previous or advected";

// One flag per unknown: 1 where the rays of some WFS beam (any time offset) from the nodes
// of its valid subapertures reach the node with a non-zero interpolation weight.
std::vector<unsigned char> seen_by_wfs(const SystemGeometry& g);

// The advection of the stacked layers by one frame of wind, on precomputed shifts.
template <class T>
class Advection {
 public:
  // `seen`: one flag per unknown, non-zero where some WFS beam sees the node (seen_by_wfs);
  // only seen nodes whose source is seen move, every other node keeps its value. Empty:
  // every node moves, with zeros shifted in at the grid edges.
  explicit Advection(const SystemGeometry& g, std::vector<unsigned char> seen = {});
  // out = advected in (out must not alias in); advances the accumulated displacement by one
  // frame. Allocates nothing.
  void apply(const T* in, T* out) noexcept;
  // Forgets the accumulated sub-cell displacement.
  void reset() noexcept;

 private:
  struct LayerShift {
    Grid grid;
    Index offset = 0;
    double ux = 0, uy = 0;  // source displacement per frame, cells: -v dt / dx
    double ax = 0, ay = 0;  // accumulated displacement not yet applied, cells
  };
  std::vector<LayerShift> layers_;
  std::vector<unsigned char> seen_;  // empty: every node moves
};

// The warm start of one geometry's solves, frame after frame: it owns the advection (and its
// accumulated displacement) and the scratch of the advected start's line search.
template <class T>
class WarmStarter {
 public:
  WarmStarter(const SystemGeometry& g, WarmStart kind);

  [[nodiscard]] WarmStart kind() const { return kind_; }
  // Whether the solve runs on the previous solution in place (kPrevious): PCG writes its x only
  // when it ends sound, so a failed frame keeps the previous solution with no copy.
  [[nodiscard]] bool in_place() const { return kind_ == WarmStart::kPrevious; }

  // Prepares the start of the frame's solve of A x = b from the previous solution x:
  //   kNone:     start = 0;
  //   kPrevious: nothing (the solve starts from x itself);
  //   kAdvected: start = x + beta (S x - x), beta in [0, 1] minimising the energy
  //              1/2 x'Ax - b'x along the step (never further from the solution in the A-norm
  //              than x), and ws.r = b - A start; done every frame, also when no layer moved,
  //              for a stable cost (two A applies).
  // Returns whether ws.r holds the start's residual (PcgOptions::residual_given). No allocation.
  bool prepare(const NormalOperator<T>& a, const Vec<T>& b, const Vec<T>& x, Vec<T>& start,
               PcgWorkspace<T>& ws) noexcept;
  // Forgets the advection's accumulated displacement (after a reset of the solution).
  void reset() noexcept;

 private:
  WarmStart kind_;
  std::optional<Advection<T>> advection_;  // kAdvected only
  Vec<T> step_, a_step_;                   // S x - x and A (S x - x)
};

}  // namespace tomo
