// Ray tracing H_w^tau through the reconstruction layers (DESIGN.md section 1):
//
//   (H x)(a) = sum_l  bilinear(x_l, p_l(a)),   p_l(a) = a (1 - h_l/H) + h_l theta + v_l tau
//
// for every aperture-plane node a. (1 - h_l/H) is the LGS cone effect (1 for an NGS),
// h_l theta the layer shift towards the guide star, v_l tau the frozen-flow shift of a frame
// tau seconds in the past (phi(x, t - tau) = phi(x + v tau, t), paper Eq. 2B-1).
//
// Because the nodes form a regular grid and the map a -> p_l(a) is a scaling plus a shift,
// the interpolation index and weight along x depend only on the node's column and along y only
// on its row: the tables are (nodes per side) entries per axis and layer, a few kB, computed
// at construction. The interpolation is done in two passes per node row: the two grid rows
// are blended in y into a row buffer (contiguous, vectorised), then the buffer is sampled in
// x. In cone coordinates an LGS at the coordinates' range samples every layer with unit step
// and one x-weight pair, so the second pass is a contiguous two-tap filter as well
// (`unit_step`). Cost per application: about 3 multiply-adds per node and layer, plus 2 per
// grid column touched.
#pragma once

#include <algorithm>
#include <vector>

#include "core/geometry.hpp"

namespace tomo {

template <class T>
class RayTrace {
 public:
  using Scalar = T;

  // Rays from the nodes `nodes` towards `star` (NGS when the range is infinite), `tau_s`
  // seconds in the past. Throws std::invalid_argument if a footprint leaves a layer's grid.
  RayTrace(const SystemGeometry& g, const Grid& nodes, const GuideStar& star, double tau_s);

  [[nodiscard]] Index rows() const { return nodes_.size(); }
  [[nodiscard]] Index cols() const { return n_unknowns_; }
  [[nodiscard]] int n_layers() const { return static_cast<int>(layers_.size()); }
  [[nodiscard]] const Grid& nodes() const { return nodes_; }

  void apply(ConstVecView<T> x, VecView<T> out) const noexcept;
  void apply_adjoint(ConstVecView<T> in, VecView<T> x) const noexcept;

  // Pieces for parallel drivers: the contribution of layer l only (accumulating).
  // `layer` points at the layer's values inside the stacked x.
  void add_layer(int l, const T* layer, T* nodes) const noexcept {  // nodes += H_l x_l
    add_layer_rows(l, layer, nodes, 0, nodes_.ny);
  }
  // The same for the node rows j0 <= j < j1 only (the rows are independent: a caller may
  // split them over threads).
  void add_layer_rows(int l, const T* layer, T* nodes, int j0, int j1) const noexcept;
  void add_layer_adjoint(int l, const T* nodes, T* layer) const noexcept;  // x_l += H_l^T nodes
  [[nodiscard]] Index layer_offset(int l) const { return layers_[l].offset; }
  // The interpolation's lower grid index on layer l for each node column (x) or row (y):
  // node column i reads grid columns lower_x(l)[i] and lower_x(l)[i] + 1 of the layer (every
  // index within the grid), and so for the rows.
  [[nodiscard]] const std::vector<int>& lower_x(int l) const { return layers_[l].x.i0; }
  [[nodiscard]] const std::vector<int>& lower_y(int l) const { return layers_[l].y.i0; }

 private:
  struct Axis {
    std::vector<int> i0;  // grid index of the lower neighbour
    std::vector<T> w1;    // weight of neighbour i0 + 1
    std::vector<T> w0;    // weight of neighbour i0 (1 - w1)
  };
  struct LayerTable {
    Axis x, y;
    int nx = 0;              // the layer grid's row length
    Index offset = 0;        // first unknown of the layer in the stacked x
    int c0 = 0;              // first grid column touched
    int span = 0;            // grid columns touched: c0 .. c0 + span - 1
    bool unit_step = false;  // x.i0[i] = c0 + i with one weight pair (w0[0], w1[0])
  };
  static constexpr int kMaxSpan = 4096;  // row buffer on the stack; wider rows take the slow path
  Grid nodes_;
  Index n_unknowns_ = 0;
  std::vector<LayerTable> layers_;
};

// out[k] = rays[k] x for every k (rays of one node grid, as the science directions): blocks
// of node rows of every ray split over `threads` threads (a fixed split: the values do not
// depend on the thread count). Allocates nothing.
template <class T>
void trace_all(const std::vector<RayTrace<T>>& rays, const Vec<T>& x, std::vector<Vec<T>>& out,
               int threads) noexcept {
  if (rays.empty()) return;
  constexpr int kRows = 8;
  const Grid& nodes = rays[0].nodes();
  const int blocks = (nodes.ny + kRows - 1) / kRows;
  const int n = int(rays.size()) * blocks;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int c = 0; c < n; ++c) {
    const RayTrace<T>& ray = rays[std::size_t(c / blocks)];
    const int j0 = (c % blocks) * kRows, j1 = std::min(nodes.ny, j0 + kRows);
    T* o = out[std::size_t(c / blocks)].data();
    std::fill(o + Index(j0) * nodes.nx, o + Index(j1) * nodes.nx, T(0));
    for (int l = 0; l < ray.n_layers(); ++l)
      ray.add_layer_rows(l, x.data() + ray.layer_offset(l), o, j0, j1);
  }
}

}  // namespace tomo
