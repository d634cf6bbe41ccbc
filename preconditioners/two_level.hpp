// A two-level preconditioner: FDPCG (fourier.hpp) plus an exact coarse-space correction that
// sees the footprints.
//
//   M^-1 r = F^-1 r + Z E^-1 Z^T r,   E = Z^T A Z
//
// F^-1 is the Fourier preconditioner, whose blocks take every beam to see the whole periodic
// grid. Z holds bilinear hat functions on a coarse grid of every s-th node of each layer
// (s = `coarse_spacing`, or a spacing per layer; nodes 0, s, 2s, ... up to the first at or
// past the layer's last node), and E is the Galerkin coarse operator formed from the
// matrix-free A itself at set-up (by probing, below), so for the smooth errors it spans it
// holds exactly what the finite footprints, the unseen regions and the wrap-around make of A: the
// part of the spectrum F^-1 gets wrong (docs/solver.md, "A preconditioner that knows the
// footprints"). An additive two-level method (a Schwarz method with one global coarse space):
// both terms are symmetric, F^-1 is positive definite and Z E^-1 Z^T positive semidefinite,
// so M^-1 is symmetric positive definite.
//
// E is sparse (a hat couples, through every beam, with the hats its rays reach on the other
// layers), and is factored once by a sparse Cholesky decomposition (Eigen's SimplicialLLT, AMD
// ordering) in double, from A in double whatever the working precision. The factor L is then
// kept as supernodes (SupernodalFactor below: runs of columns that share their rows, each a
// dense block), in T: the triangular solves stream 4 (float) or 8 (double) bytes per nonzero
// instead of a value and a row index, with unit-stride inner loops. For float, the coarse
// operator applied is (L~ L~^T)^-1 with L~ the float-rounded factor: still exactly symmetric
// positive definite (L~ is triangular with a positive diagonal), within E's condition number
// times float's rounding of E^-1. Set-up (the constructor) allocates and may throw; it is
// slower than FD's (seconds on the ELT cases: an RTC builds it beside the loop).
//
// E is formed by probing: A is applied to the sum of the hats of a group of coarse nodes, and
// Z^T A Z of the sum gives each member c its column's rows i >= c (E's lower triangle, all
// that is kept), which no other member of the group couples with: one A per group instead
// of one per coarse node. The couplings are bounded from the ray traces' tables (the hats on
// each layer that any beam's rays reach from a hat's support, widened by the gradient's
// stencil, and the regulariser's neighbours on its own layer). Every value so formed is the
// one a column of its own gives, bit for bit: the other hats of its group add exact zeros
// wherever it is read.
// That holds while the bounds do, which the tests check against E formed one column at a
// time; a nonzero value in a row that no member's bound holds shows a bound broken, and the
// set-up then forms E one column at a time instead (`coarse_probed()` says which it did). A
// broken bound whose value falls in a row another member reads, or in one another member
// only couples with, would not show there: the first would be added to that member's entry,
// the second dropped.
//
// apply allocates nothing; every value it computes is a fixed sum in a fixed order (the
// restriction per coarse node, the prolongation per fine node, the triangular solves' sums
// fixed by the factor's structure), so the result does not depend on the thread count.
#pragma once

#include <Eigen/SparseCore>
#include <memory>
#include <vector>

#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"

namespace tomo {

// The coarse spacing's bounds, in fine nodes.
inline constexpr int kMinCoarseSpacing = 2;
inline constexpr int kMaxCoarseSpacing = 1024;

// L of E = P^T L L^T P as supernodes: each a run of consecutive columns whose rows below the
// run are the same, stored as one dense row-major block (its rows: the run's own columns, whose
// upper triangle is unused, then the shared rows below), values in S. solve_in_place applies
// (L L^T)^-1 in double arithmetic, allocating nothing (`work`: at least work_size() doubles).
//
// A supernode of at least kParallelValues stored values (the few large ones at the root of the
// elimination tree, which hold most of the nonzeros) keeps the inverse of its diagonal block
// instead of the block, so that both of its steps are products whose rows (forward) or columns
// (backward) are independent: those run on every thread. Each value is still one fixed sum in
// a fixed order, so the result does not depend on the thread count. The operator applied is
// F^T F with F the forward pass over the stored values: symmetric positive definite whatever
// their rounding (F is triangular with a positive diagonal).
//
// The other supernodes are split, by the elimination tree, into a top part (every ancestor of
// a large supernode, and as much of the tree above the split as balances the rest) and two
// groups of whole subtrees of about equal size, which run on two threads: in the backward pass
// a subtree reads only its ancestors and writes only its own columns; in the forward pass its
// updates of the top part's rows go to a buffer per group, added to them (group 0's plus group
// 1's) before the top part is solved. The split depends on the structure alone, so the sums
// are the same on any thread count.
template <class S>
class SupernodalFactor {
 public:
  static constexpr Index kParallelValues = Index(1) << 17;
  SupernodalFactor() = default;
  // From a lower-triangular column-major L with each column's diagonal first and its rows
  // ascending (Eigen's SimplicialLLT::matrixL()); throws std::logic_error otherwise. `threads`:
  // for the large supernodes' steps (0: OpenMP's default); `large`: the stored values from
  // which a supernode is large.
  explicit SupernodalFactor(const Eigen::SparseMatrix<double>& l, int threads = 1,
                            Index large = kParallelValues);

  [[nodiscard]] Index size() const { return n_; }
  [[nodiscard]] Index nonzeros() const { return nonzeros_; }
  [[nodiscard]] Index stored_values() const { return Index(values_.size()); }
  [[nodiscard]] Index supernodes() const { return Index(nodes_.size()); }
  [[nodiscard]] Index max_width() const { return max_width_; }
  [[nodiscard]] Index work_size() const { return 4 * max_width_ + 2 * Index(top_columns_.size()); }
  // Stored values of the two groups' supernodes (run side by side on two threads).
  [[nodiscard]] Index group_values(int g) const { return group_values_[std::size_t(g)]; }
  // Stored values in the supernodes run on every thread.
  [[nodiscard]] Index parallel_values() const { return parallel_values_; }

  void solve_in_place(double* x, double* work) const noexcept;

 private:
  struct Node {
    Index col = 0, width = 0;    // its columns: [col, col + width)
    Index rows = 0, n_rows = 0;  // its rows: rows_[rows, rows + n_rows), the first `width`
                                 // its own columns
    Index values = 0;            // its block: values_[values, values + n_rows * width)
    bool inverted = false;       // the diagonal block holds its inverse (a large node)
  };
  void forward_inverted(const Node& nd, double* x, double* work) const noexcept;
  void backward_inverted(const Node& nd, double* x, double* work) const noexcept;
  // A small supernode's forward step, its updates of row r to x[r] or, where targets[i] >= n,
  // to buffer[targets[i] - n]; and its backward step (`work`: its width).
  void forward_small(const Node& nd, const int* targets, double* x, double* buffer) const noexcept;
  void backward_small(const Node& nd, double* x, double* work) const noexcept;
  // Splits the small supernodes into the top part and two groups (the class comment).
  void split(const std::vector<Index>& node_of_column);

  int threads_ = 1;
  Index n_ = 0, nonzeros_ = 0, max_width_ = 0, parallel_values_ = 0;
  std::vector<Node> nodes_;
  std::vector<int> rows_;
  // The forward pass's targets, per row of rows_: the row itself, or n_ + its place among the
  // top part's columns for a group's update of a top row.
  std::vector<int> targets_;
  std::vector<Index> groups_[2], top_;  // supernodes, ascending
  std::vector<int> top_columns_;        // the top part's columns, in their buffer order
  Index group_values_[2] = {0, 0};
  std::vector<S> values_;
};

// How the set-up forms E = Z^T A Z: by probing groups of coarse nodes (the default), or one
// application of A per coarse node (the reference the probed E is tested against).
enum class CoarseForming { probed, by_columns };

template <class T>
class TwoLevelPreconditioner {
 public:
  using Scalar = T;
  // `a`: the operator whose Galerkin coarse operator is formed, read at set-up only (for
  // float, E is formed from a double operator with the geometry's weights instead).
  // `layer_spacings`: one spacing per layer (in the geometry's layer order), which then
  // replace `coarse_spacing`; empty: `coarse_spacing` on every layer.
  TwoLevelPreconditioner(const SystemGeometry& g, const NormalOperator<T>& a, int coarse_spacing,
                         FourierOptions fourier = {}, const std::vector<int>& layer_spacings = {},
                         CoarseForming forming = CoarseForming::probed);
  TwoLevelPreconditioner(const TwoLevelPreconditioner&) = delete;
  TwoLevelPreconditioner& operator=(const TwoLevelPreconditioner&) = delete;

  [[nodiscard]] Index rows() const { return n_; }
  [[nodiscard]] Index cols() const { return n_; }
  [[nodiscard]] Index coarse_size() const { return coarse_n_; }
  [[nodiscard]] int spacing(int layer) const { return layers_[std::size_t(layer)].s; }
  // Nonzeros of the coarse operator E and of its Cholesky factor.
  [[nodiscard]] Index coarse_nonzeros() const { return coarse_nonzeros_; }
  [[nodiscard]] Index factor_nonzeros() const { return factor_.nonzeros(); }
  [[nodiscard]] const SupernodalFactor<T>& factor() const { return factor_; }
  // Whether the set-up formed E by probing (else one column at a time: asked for, or a value
  // fell outside the bounds), and the applications of A it made to form E (the groups, or
  // coarse_size()).
  [[nodiscard]] bool coarse_probed() const { return coarse_probed_; }
  [[nodiscard]] Index probe_applications() const { return probe_applications_; }

  void apply(ConstVecView<T> r, VecView<T> z) const noexcept;
  void apply_adjoint(ConstVecView<T> r, VecView<T> z) const noexcept { apply(r, z); }

 private:
  struct CoarseLayer {
    Index fine_offset = 0, coarse_offset = 0;
    int s = 0;  // the layer's coarse spacing
    int nx = 0, ny = 0, cnx = 0, cny = 0;
  };
  // y = Z^T x and x += Z y on contiguous vectors of the fine (U) and coarse (double) sizes.
  template <class U>
  void restrict_values(const U* x, double* y) const noexcept;
  template <class U>
  void prolong(const double* y, U* x) const noexcept;
  // A bound on the coarse nodes each coarse node couples with through A (sorted; the class
  // comment), from the operator's ray traces.
  [[nodiscard]] std::vector<std::vector<int>> couplings(const SystemGeometry& g,
                                                        const ForwardModel<double>& m) const;
  // E's lower triangle into `entries`: by probing (false when a value fell outside the bounds,
  // `entries` then incomplete) or one column at a time.
  bool form_probed(const SystemGeometry& g, const NormalOperator<double>& a,
                   std::vector<Eigen::Triplet<double>>& entries);
  void form_by_columns(const NormalOperator<double>& a,
                       std::vector<Eigen::Triplet<double>>& entries);

  Index n_ = 0;
  int threads_ = 1;
  int spacing_ = 0;
  std::unique_ptr<FourierPreconditioner<T>> fd_;
  std::vector<CoarseLayer> layers_;
  Index coarse_n_ = 0;
  Index coarse_nonzeros_ = 0;
  Index probe_applications_ = 0;
  bool coarse_probed_ = false;
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> perm_, perm_inv_;
  SupernodalFactor<T> factor_;
  mutable Vec<double> coarse_rhs_, permuted_, work_;  // apply's scratch
};

}  // namespace tomo
