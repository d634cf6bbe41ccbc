#include "preconditioners/two_level.hpp"

#include <omp.h>

#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace tomo {

namespace {

// Coarse nodes along an axis of n fine nodes, at every s-th: 0, s, 2s, ... up to the first at
// or past n - 1 (so every fine node lies between two coarse ones).
int coarse_count(int n, int s) { return n <= 1 ? 1 : (n - 1 + s - 1) / s + 1; }

// sum_k a[k] x[k] in double, with eight partial sums (so that it vectorises) in a fixed order.
template <class S>
double dot(const S* a, const double* x, Index n) noexcept {
  double p[8] = {};
  Index k = 0;
  for (; k + 8 <= n; k += 8)
    for (int u = 0; u < 8; ++u) p[u] += double(a[k + u]) * x[k + u];
  double sum = ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7]));
  for (; k < n; ++k) sum += double(a[k]) * x[k];
  return sum;
}

// y[k] -= a[k] v, k < n.
template <class S>
void axpy_minus(const S* a, double v, double* y, Index n) noexcept {
  for (Index k = 0; k < n; ++k) y[k] -= double(a[k]) * v;
}

// y[k] = -sum_i b[i w + k] x[r[i]] over the rows i in [i0, m) of a block of width w. A narrow
// block's sums would be one chain of dependent additions per column: eight partial sums over
// interleaved rows (fixed, whatever the thread count) keep the adder busy.
template <class S>
void gather_rows(const S* b, const int* r, const double* x, Index w, Index i0, Index m,
                 double* y) noexcept {
  constexpr Index kNarrow = 32, kWays = 8;
  if (w >= kNarrow) {
    std::fill(y, y + w, 0.0);
    for (Index i = i0; i < m; ++i) axpy_minus(b + i * w, x[r[i]], y, w);
    return;
  }
  double acc[kWays][kNarrow];
  for (Index u = 0; u < kWays; ++u) std::fill(acc[u], acc[u] + w, 0.0);
  Index i = i0;
  for (; i + kWays <= m; i += kWays)
    for (Index u = 0; u < kWays; ++u) axpy_minus(b + (i + u) * w, -x[r[i + u]], acc[u], w);
  for (; i < m; ++i) axpy_minus(b + i * w, -x[r[i]], acc[0], w);
  for (Index k = 0; k < w; ++k)
    y[k] = -(((acc[0][k] + acc[1][k]) + (acc[2][k] + acc[3][k])) +
             ((acc[4][k] + acc[5][k]) + (acc[6][k] + acc[7][k])));
}

}  // namespace

template <class S>
SupernodalFactor<S>::SupernodalFactor(const Eigen::SparseMatrix<double>& l, int threads,
                                      Index large)
    : threads_(threads > 0 ? threads : omp_get_max_threads()), n_(l.cols()) {
  // Each column's rows (diagonal first, ascending), checked.
  std::vector<Index> start(std::size_t(n_) + 1, 0);
  std::vector<int> all_rows;
  std::vector<double> all_values;
  for (Index j = 0; j < n_; ++j) {
    start[std::size_t(j)] = Index(all_rows.size());
    for (Eigen::SparseMatrix<double>::InnerIterator it(l, j); it; ++it) {
      const bool first = Index(all_rows.size()) == start[std::size_t(j)];
      if ((first && it.row() != j) || (!first && it.row() <= all_rows.back()))
        throw std::logic_error("SupernodalFactor: column " + std::to_string(j) +
                               " of L is not diagonal first with ascending rows");
      all_rows.push_back(int(it.row()));
      all_values.push_back(it.value());
    }
    if (Index(all_rows.size()) == start[std::size_t(j)] || !(all_values[start[j]] > 0))
      throw std::logic_error("SupernodalFactor: column " + std::to_string(j) +
                             " of L has no positive diagonal");
  }
  start[std::size_t(n_)] = Index(all_rows.size());
  nonzeros_ = Index(all_rows.size());
  auto count = [&](Index j) { return start[std::size_t(j) + 1] - start[std::size_t(j)]; };
  // Column j + 1 joins j's supernode when its rows are j's without j itself.
  for (Index j = 0; j < n_;) {
    Index w = 1;
    while (j + w < n_) {
      const Index prev = j + w - 1, next = j + w;
      if (count(next) != count(prev) - 1) break;
      if (!std::equal(all_rows.begin() + start[prev] + 1, all_rows.begin() + start[prev + 1],
                      all_rows.begin() + start[next]))
        break;
      ++w;
    }
    Node node;
    node.col = j;
    node.width = w;
    node.rows = Index(rows_.size());
    node.n_rows = count(j);
    node.values = Index(values_.size());
    rows_.insert(rows_.end(), all_rows.begin() + start[j], all_rows.begin() + start[j + 1]);
    values_.resize(values_.size() + std::size_t(node.n_rows * w), S(0));
    // Column c = j + k has rows rows_[node.rows + k ...]: row i of the block (i >= k) holds
    // L(rows[i], c) at i * w + k.
    node.inverted = node.n_rows * w >= large;
    Mat<double> diagonal;
    if (node.inverted) diagonal = Mat<double>::Zero(w, w);
    for (Index k = 0; k < w; ++k)
      for (Index p = start[j + k]; p < start[j + k + 1]; ++p) {
        const Index i = p - start[j + k] + k;
        if (i < w && node.inverted)
          diagonal(i, k) = all_values[std::size_t(p)];
        else
          values_[std::size_t(node.values + i * w + k)] = S(all_values[std::size_t(p)]);
      }
    if (node.inverted) {  // the diagonal block's inverse, lower triangular, formed in double
      const Mat<double> inverse =
          diagonal.triangularView<Eigen::Lower>().solve(Mat<double>::Identity(w, w));
      for (Index i = 0; i < w; ++i)
        for (Index k = 0; k <= i; ++k)
          values_[std::size_t(node.values + i * w + k)] = S(inverse(i, k));
      parallel_values_ += node.n_rows * w;
    }
    max_width_ = std::max(max_width_, w);
    nodes_.push_back(node);
    j += w;
  }
  std::vector<Index> node_of_column(static_cast<std::size_t>(n_));
  for (Index s = 0; s < Index(nodes_.size()); ++s)
    for (Index k = 0; k < nodes_[std::size_t(s)].width; ++k)
      node_of_column[std::size_t(nodes_[std::size_t(s)].col + k)] = s;
  split(node_of_column);
}

template <class S>
void SupernodalFactor<S>::split(const std::vector<Index>& node_of_column) {
  const Index count = Index(nodes_.size());
  // The elimination tree of the supernodes: a supernode's parent holds its first row below.
  std::vector<Index> size(std::size_t(count), 0);
  std::vector<char> has_large(std::size_t(count), 0);
  std::vector<std::vector<Index>> children(static_cast<std::size_t>(count));
  std::vector<Index> roots;
  for (Index s = 0; s < count; ++s) {  // children before parents (column order)
    const Node& nd = nodes_[std::size_t(s)];
    size[std::size_t(s)] += nd.n_rows * nd.width;
    if (nd.inverted) has_large[std::size_t(s)] = 1;
    if (nd.n_rows > nd.width) {
      const Index p = node_of_column[std::size_t(rows_[std::size_t(nd.rows + nd.width)])];
      children[std::size_t(p)].push_back(s);
      size[std::size_t(p)] += size[std::size_t(s)];
      has_large[std::size_t(p)] |= has_large[std::size_t(s)];
    } else {
      roots.push_back(s);
    }
  }
  // From the roots down: a frontier subtree with a large supernode, or one too large for the
  // two groups to balance, joins the top part and hands its children to the frontier.
  std::vector<char> group(std::size_t(count), 2);
  std::vector<Index> frontier = roots;
  std::vector<Index> members[2];
  for (;;) {
    std::sort(frontier.begin(), frontier.end(), [&](Index a, Index b) {
      return size[std::size_t(a)] != size[std::size_t(b)]
                 ? size[std::size_t(a)] > size[std::size_t(b)]
                 : a < b;
    });
    auto expand = [&](std::size_t at) {
      const Index s = frontier[at];
      frontier.erase(frontier.begin() + std::ptrdiff_t(at));
      frontier.insert(frontier.end(), children[std::size_t(s)].begin(),
                      children[std::size_t(s)].end());
    };
    bool expanded = false;
    for (std::size_t at = 0; at < frontier.size(); ++at)
      if (has_large[std::size_t(frontier[at])]) {
        expand(at);
        expanded = true;
        break;
      }
    if (expanded) continue;
    members[0].clear();
    members[1].clear();
    if (frontier.empty()) break;  // all in the top part: one thread
    // Largest first into the lighter group.
    Index load[2] = {0, 0}, total = 0;
    for (const Index s : frontier) {
      const int g = load[1] < load[0] ? 1 : 0;
      load[g] += size[std::size_t(s)];
      members[g].push_back(s);
      total += size[std::size_t(s)];
    }
    if (std::max(load[0], load[1]) * 100 <= total * 55) break;
    expand(0);
  }
  for (int g = 0; g < 2; ++g) {
    std::vector<Index> stack = members[g];
    while (!stack.empty()) {
      const Index s = stack.back();
      stack.pop_back();
      group[std::size_t(s)] = char(g);
      group_values_[g] += nodes_[std::size_t(s)].n_rows * nodes_[std::size_t(s)].width;
      stack.insert(stack.end(), children[std::size_t(s)].begin(), children[std::size_t(s)].end());
    }
  }
  std::vector<int> top_place(std::size_t(n_), -1);
  for (Index s = 0; s < count; ++s) {
    const Node& nd = nodes_[std::size_t(s)];
    if (group[std::size_t(s)] == 2) {
      top_.push_back(s);
      for (Index k = 0; k < nd.width; ++k) {
        top_place[std::size_t(nd.col + k)] = int(top_columns_.size());
        top_columns_.push_back(int(nd.col + k));
      }
    } else {
      groups_[int(group[std::size_t(s)])].push_back(s);
    }
  }
  targets_ = rows_;
  for (const std::vector<Index>& members_of : groups_)
    for (const Index s : members_of) {
      const Node& nd = nodes_[std::size_t(s)];
      for (Index i = nd.width; i < nd.n_rows; ++i) {
        const int r = rows_[std::size_t(nd.rows + i)];
        if (top_place[std::size_t(r)] >= 0)
          targets_[std::size_t(nd.rows + i)] = int(n_) + top_place[std::size_t(r)];
      }
    }
}

// A large node's forward step: its columns' values x_c = W x_c (W the inverse of its diagonal
// block: a dot per row, rows split over the threads), then the rows below take them.
template <class S>
void SupernodalFactor<S>::forward_inverted(const Node& nd, double* x, double* work) const noexcept {
  const Index w = nd.width, m = nd.n_rows;
  const S* b = values_.data() + nd.values;
  const int* r = rows_.data() + nd.rows;
  double* xc = x + nd.col;
#pragma omp parallel num_threads(threads_)
  {
    // Row i of W has i + 1 values: interleaved chunks of rows even out the triangle.
#pragma omp for schedule(static, 16)
    for (Index i = 0; i < w; ++i) work[i] = dot(b + i * w, xc, i + 1);
#pragma omp for schedule(static)
    for (Index i = 0; i < w; ++i) xc[i] = work[i];
#pragma omp for schedule(static)
    for (Index i = w; i < m; ++i) x[r[i]] -= dot(b + i * w, xc, w);
  }
}

// A large node's backward step: x_c -= B^T x_below (the rows below), then x_c = W^T x_c, each
// over chunks of columns split over the threads, every column's sum over the rows in order.
template <class S>
void SupernodalFactor<S>::backward_inverted(const Node& nd, double* x,
                                            double* work) const noexcept {
  constexpr Index kChunk = 64;
  const Index w = nd.width, m = nd.n_rows;
  const S* b = values_.data() + nd.values;
  const int* r = rows_.data() + nd.rows;
  double* xc = x + nd.col;
  double* y = work + w;
  const Index chunks = (w + kChunk - 1) / kChunk;
#pragma omp parallel num_threads(threads_)
  {
#pragma omp for schedule(static)
    for (Index c = 0; c < chunks; ++c) {
      const Index k0 = c * kChunk, n = std::min(kChunk, w - k0);
      std::fill(work + k0, work + k0 + n, 0.0);
      for (Index i = w; i < m; ++i) axpy_minus(b + i * w + k0, x[r[i]], work + k0, n);
      for (Index k = k0; k < k0 + n; ++k) y[k] = xc[k] + work[k];
    }
    // (W^T y)_k = sum_{i >= k} W_ik y_i.
#pragma omp for schedule(static, 1)
    for (Index c = 0; c < chunks; ++c) {
      const Index k0 = c * kChunk, n = std::min(kChunk, w - k0);
      std::fill(work + k0, work + k0 + n, 0.0);
      for (Index i = k0; i < w; ++i)
        axpy_minus(b + i * w + k0, -y[i], work + k0, std::min(n, i - k0 + 1));
      for (Index k = k0; k < k0 + n; ++k) xc[k] = work[k];
    }
  }
}

template <class S>
void SupernodalFactor<S>::forward_small(const Node& nd, const int* targets, double* x,
                                        double* buffer) const noexcept {
  // The diagonal block by forward substitution, then the rows below take its columns' values
  // (a dot per row).
  const Index w = nd.width;
  const S* b = values_.data() + nd.values;
  double* xc = x + nd.col;
  for (Index i = 0; i < w; ++i) xc[i] = (xc[i] - dot(b + i * w, xc, i)) / double(b[i * w + i]);
  for (Index i = w; i < nd.n_rows; ++i) {
    const int t = targets[i];
    (t < n_ ? x[t] : buffer[t - n_]) -= dot(b + i * w, xc, w);
  }
}

template <class S>
void SupernodalFactor<S>::backward_small(const Node& nd, double* x, double* work) const noexcept {
  // The columns take the rows below, then the diagonal block by back substitution.
  const Index w = nd.width;
  const S* b = values_.data() + nd.values;
  const int* r = rows_.data() + nd.rows;
  double* xc = x + nd.col;
  gather_rows(b, r, x, w, w, nd.n_rows, work);
  for (Index k = 0; k < w; ++k) xc[k] += work[k];
  for (Index i = w - 1; i >= 0; --i) {
    xc[i] /= double(b[i * w + i]);
    axpy_minus(b + i * w, xc[i], xc, i);
  }
}

template <class S>
void SupernodalFactor<S>::solve_in_place(double* x, double* work) const noexcept {
  // work: the large supernodes' 2 widths, a width per group, a top-part buffer per group.
  double* group_work = work + 2 * max_width_;
  const Index top = Index(top_columns_.size());
  double* buffers = work + 4 * max_width_;
  std::fill(buffers, buffers + 2 * top, 0.0);
  // L y = x: the two groups side by side, their updates of the top part's rows added to them,
  // then the top part in order.
#pragma omp parallel num_threads(std::min(threads_, 2))
  {
    const int n = omp_get_num_threads(), t = omp_get_thread_num();
    for (int g = 0; g < 2; ++g)
      if (g % n == t)
        for (const Index s : groups_[g]) {
          const Node& nd = nodes_[std::size_t(s)];
          forward_small(nd, targets_.data() + nd.rows, x, buffers + g * top);
        }
  }
  for (Index k = 0; k < top; ++k) x[top_columns_[std::size_t(k)]] += buffers[k] + buffers[top + k];
  for (const Index s : top_) {
    const Node& nd = nodes_[std::size_t(s)];
    if (nd.inverted)
      forward_inverted(nd, x, work);
    else
      forward_small(nd, rows_.data() + nd.rows, x, nullptr);
  }
  // L^T z = y: the top part from its last supernode, then the two groups side by side.
  for (auto it = top_.rbegin(); it != top_.rend(); ++it) {
    const Node& nd = nodes_[std::size_t(*it)];
    if (nd.inverted)
      backward_inverted(nd, x, work);
    else
      backward_small(nd, x, group_work);
  }
#pragma omp parallel num_threads(std::min(threads_, 2))
  {
    const int n = omp_get_num_threads(), t = omp_get_thread_num();
    for (int g = 0; g < 2; ++g)
      if (g % n == t)
        for (auto it = groups_[g].rbegin(); it != groups_[g].rend(); ++it)
          backward_small(nodes_[std::size_t(*it)], x, group_work + g * max_width_);
  }
}

template class SupernodalFactor<float>;
template class SupernodalFactor<double>;

template <class T>
TwoLevelPreconditioner<T>::TwoLevelPreconditioner(const SystemGeometry& g,
                                                  const NormalOperator<T>& a, int coarse_spacing,
                                                  FourierOptions fourier,
                                                  const std::vector<int>& layer_spacings,
                                                  CoarseForming forming)
    : n_(g.n_unknowns()),
      threads_(fourier.threads > 0 ? fourier.threads : omp_get_max_threads()),
      spacing_(coarse_spacing) {
  if (spacing_ < kMinCoarseSpacing || spacing_ > kMaxCoarseSpacing)
    throw std::invalid_argument("TwoLevelPreconditioner: coarse_spacing: got " +
                                std::to_string(spacing_) + ", expected " +
                                std::to_string(kMinCoarseSpacing) + " to " +
                                std::to_string(kMaxCoarseSpacing) + " fine nodes");
  // One spacing for every layer, or one per layer, checked before anything is built.
  if (!layer_spacings.empty() && int(layer_spacings.size()) != g.n_layers())
    throw std::invalid_argument("TwoLevelPreconditioner: coarse_layer_spacings: got " +
                                std::to_string(layer_spacings.size()) + " values, expected " +
                                std::to_string(g.n_layers()) + " (one per layer) or none");
  std::vector<int> per_layer(std::size_t(g.n_layers()), spacing_);
  for (std::size_t l = 0; l < layer_spacings.size(); ++l) {
    if (layer_spacings[l] < kMinCoarseSpacing || layer_spacings[l] > kMaxCoarseSpacing)
      throw std::invalid_argument(
          "TwoLevelPreconditioner: coarse_layer_spacings[" + std::to_string(l) + "]: got " +
          std::to_string(layer_spacings[l]) + ", expected " + std::to_string(kMinCoarseSpacing) +
          " to " + std::to_string(kMaxCoarseSpacing) + " fine nodes");
    per_layer[l] = layer_spacings[l];
  }
  fd_ = std::make_unique<FourierPreconditioner<T>>(g, fourier);
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    CoarseLayer c;
    c.fine_offset = g.layer_offset(l);
    c.coarse_offset = coarse_n_;
    c.nx = grid.nx;
    c.ny = grid.ny;
    c.s = per_layer[std::size_t(l)];
    c.cnx = coarse_count(grid.nx, c.s);
    c.cny = coarse_count(grid.ny, c.s);
    coarse_n_ += Index(c.cnx) * c.cny;
    layers_.push_back(c);
  }
  // E = Z^T A Z, by probing (the class comment), in double whatever T (for float, from a
  // double operator with the geometry's weights, every beam active: what `a` holds at set-up),
  // so that the factor does not depend on float rounding of the large data terms (an E formed
  // from the float A gave the same warm-started errors on elt_8lgs_wide multi, to 2-3 digits).
  // Its lower triangle is kept (E is symmetric to rounding).
  std::unique_ptr<NormalOperator<double>> own;
  const NormalOperator<double>* ad = nullptr;
  if constexpr (std::is_same_v<T, double>) {
    ad = &a;
  } else {
    own = std::make_unique<NormalOperator<double>>(g, threads_);
    ad = own.get();
  }
  std::vector<Eigen::Triplet<double>> entries;
  if (forming == CoarseForming::by_columns || !form_probed(g, *ad, entries)) {
    entries.clear();
    form_by_columns(*ad, entries);
  }
  Eigen::SparseMatrix<double> e(coarse_n_, coarse_n_);
  e.setFromTriplets(entries.begin(), entries.end());
  coarse_nonzeros_ = 2 * e.nonZeros() - coarse_n_;
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> llt(e.selfadjointView<Eigen::Lower>());
  if (llt.info() != Eigen::Success)
    throw std::runtime_error("TwoLevelPreconditioner: the coarse operator Z^T A Z (" +
                             std::to_string(coarse_n_) + " coarse nodes) is not positive definite");
  perm_ = llt.permutationP();
  perm_inv_ = llt.permutationPinv();
  factor_ = SupernodalFactor<T>(llt.matrixL().nestedExpression(), threads_);
  coarse_rhs_.resize(coarse_n_);
  permuted_.resize(coarse_n_);
  work_.resize(factor_.work_size());
}

template <class T>
std::vector<std::vector<int>> TwoLevelPreconditioner<T>::couplings(
    const SystemGeometry& g, const ForwardModel<double>& m) const {
  // A subaperture's slopes read only its own nodes, os + 1 a side (sh_gradient.hpp: its edges,
  // or with an amplitude map its cells' corners), and its noise weight couples only its own
  // two slopes: through
  // G^T C^-1 G a pupil node couples with the nodes at most os away. The regulariser L^T L
  // reaches two nodes either way on the layer (the 5-point stencil twice).
  const int reach = g.oversampling();
  constexpr int kRegulariserReach = 2;
  std::vector<std::vector<int>> out(static_cast<std::size_t>(coarse_n_));
  std::vector<Index> seen(static_cast<std::size_t>(coarse_n_), -1);
  // The coarse nodes of layer l whose hat support (fine nodes within s - 1 of the node) meets
  // fine columns [x0, x1] and rows [y0, y1], into c's list.
  auto add = [&](Index c, int l, int x0, int x1, int y0, int y1) {
    const CoarseLayer& cl = layers_[std::size_t(l)];
    x0 = std::max(x0, 0);
    y0 = std::max(y0, 0);
    x1 = std::min(x1, cl.nx - 1);
    y1 = std::min(y1, cl.ny - 1);
    if (x0 > x1 || y0 > y1) return;
    // Hat ci covers the fine nodes in ((ci - 1) s, (ci + 1) s): it meets [x0, x1] from
    // ci = x0 / s to ci = ceil(x1 / s).
    const int ci0 = x0 / cl.s, ci1 = std::min(cl.cnx - 1, (x1 + cl.s - 1) / cl.s);
    const int cj0 = y0 / cl.s, cj1 = std::min(cl.cny - 1, (y1 + cl.s - 1) / cl.s);
    for (int cj = cj0; cj <= cj1; ++cj)
      for (int ci = ci0; ci <= ci1; ++ci) {
        const Index k = cl.coarse_offset + Index(cj) * cl.cnx + ci;
        if (seen[std::size_t(k)] == c) continue;
        seen[std::size_t(k)] = c;
        out[std::size_t(c)].push_back(int(k));
      }
  };
  // The nodes (columns or rows) whose interpolation reads a grid index in [lo, hi]: [first,
  // last], last < first when none does.
  auto readers = [](const std::vector<int>& lower, int lo, int hi, int& first, int& last) {
    first = int(lower.size());
    last = -1;
    for (int i = 0; i < int(lower.size()); ++i)
      if (lower[std::size_t(i)] <= hi && lower[std::size_t(i)] + 1 >= lo) {
        first = std::min(first, i);
        last = i;
      }
  };
  // The grid indices that nodes [first, last] read.
  auto read = [](const std::vector<int>& lower, int first, int last, int& lo, int& hi) {
    lo = lower[std::size_t(first)];
    hi = lo + 1;
    for (int i = first; i <= last; ++i) {
      lo = std::min(lo, lower[std::size_t(i)]);
      hi = std::max(hi, lower[std::size_t(i)] + 1);
    }
  };
  for (int l = 0; l < int(layers_.size()); ++l) {
    const CoarseLayer& cl = layers_[std::size_t(l)];
    for (int cj = 0; cj < cl.cny; ++cj)
      for (int ci = 0; ci < cl.cnx; ++ci) {
        const Index c = cl.coarse_offset + Index(cj) * cl.cnx + ci;
        const int x0 = std::max(0, (ci - 1) * cl.s + 1),
                  x1 = std::min(cl.nx - 1, (ci + 1) * cl.s - 1);
        const int y0 = std::max(0, (cj - 1) * cl.s + 1),
                  y1 = std::min(cl.ny - 1, (cj + 1) * cl.s - 1);
        add(c, l, x0 - kRegulariserReach, x1 + kRegulariserReach, y0 - kRegulariserReach,
            y1 + kRegulariserReach);
        for (int b = 0; b < m.n_beams(); ++b) {
          const RayTrace<double>& ray = m.ray(b);
          int i0 = 0, i1 = 0, j0 = 0, j1 = 0;
          readers(ray.lower_x(l), x0, x1, i0, i1);
          readers(ray.lower_y(l), y0, y1, j0, j1);
          if (i1 < i0 || j1 < j0) continue;  // this beam does not see the hat
          i0 = std::max(0, i0 - reach);
          j0 = std::max(0, j0 - reach);
          i1 = std::min(ray.nodes().nx - 1, i1 + reach);
          j1 = std::min(ray.nodes().ny - 1, j1 + reach);
          for (int k = 0; k < int(layers_.size()); ++k) {
            int gx0 = 0, gx1 = 0, gy0 = 0, gy1 = 0;
            read(ray.lower_x(k), i0, i1, gx0, gx1);
            read(ray.lower_y(k), j0, j1, gy0, gy1);
            add(c, k, gx0, gx1, gy0, gy1);
          }
        }
        std::sort(out[std::size_t(c)].begin(), out[std::size_t(c)].end());
      }
  }
  return out;
}

template <class T>
bool TwoLevelPreconditioner<T>::form_probed(const SystemGeometry& g,
                                            const NormalOperator<double>& a,
                                            std::vector<Eigen::Triplet<double>>& entries) {
  const std::vector<std::vector<int>> bound = couplings(g, a.model());
  const auto nc = static_cast<std::size_t>(coarse_n_);
  // Only E's lower triangle is kept, so a member c reads its column's rows i >= c alone: no
  // other member may couple with those, while rows i < c may be shared with other members
  // that do not read them. Per row, the last group in which a member reads it (`read`, with
  // that member in `owner`) and the last in which one couples with it without reading it.
  std::vector<Index> read(nc, -1), shared(nc, -1);
  std::vector<int> owner(nc, -1);
  std::vector<char> grouped(nc, 0);
  std::vector<int> members;
  // The nodes with the most couplings first (those of the high layers, which the beams' rays
  // spread over every layer).
  std::vector<std::size_t> order(nc);
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t x, std::size_t y) { return bound[x].size() > bound[y].size(); });
  Vec<double> probe = Vec<double>::Zero(coarse_n_), col(coarse_n_);
  Vec<double> fine(n_), afine(n_);
  Index left = coarse_n_, groups = 0;
  for (Index k = 0; left > 0; ++k) {
    // The next group: in that order, every coarse node that fits (greedy; the first node left
    // always joins).
    members.clear();
    for (const std::size_t c : order) {
      if (grouped[c] != 0) continue;
      const std::vector<int>& rows = bound[c];
      const bool fits = std::none_of(rows.begin(), rows.end(), [&](int i) {
        const auto r = std::size_t(i);
        return read[r] == k || (r >= c && shared[r] == k);
      });
      if (!fits) continue;
      for (const int i : rows) {
        const auto r = std::size_t(i);
        if (r >= c) {
          read[r] = k;
          owner[r] = int(c);
        } else {
          shared[r] = k;
        }
      }
      grouped[c] = 1;
      members.push_back(int(c));
      --left;
    }
    for (const int c : members) probe[c] = 1.0;
    fine.setZero();
    prolong(probe.data(), fine.data());
    a.apply(fine, afine);
    restrict_values(afine.data(), col.data());
    for (const int c : members) probe[c] = 0.0;
    ++groups;
    for (Index i = 0; i < coarse_n_; ++i) {
      if (col[i] == 0.0) continue;
      const auto r = std::size_t(i);
      if (read[r] == k) {
        entries.emplace_back(i, owner[r], col[i]);
      } else if (shared[r] != k) {
        return false;  // outside every member's bound
      }
    }
  }
  probe_applications_ = groups;
  coarse_probed_ = true;
  return true;
}

template <class T>
void TwoLevelPreconditioner<T>::form_by_columns(const NormalOperator<double>& a,
                                                std::vector<Eigen::Triplet<double>>& entries) {
  Vec<double> unit = Vec<double>::Zero(coarse_n_), col(coarse_n_);
  Vec<double> fine(n_), afine(n_);
  for (Index c = 0; c < coarse_n_; ++c) {
    unit[c] = 1.0;
    fine.setZero();
    prolong(unit.data(), fine.data());
    a.apply(fine, afine);
    restrict_values(afine.data(), col.data());
    unit[c] = 0.0;
    for (Index i = c; i < coarse_n_; ++i)
      if (col[i] != 0.0) entries.emplace_back(i, c, col[i]);
  }
  probe_applications_ = coarse_n_;
}

template <class T>
template <class U>
void TwoLevelPreconditioner<T>::restrict_values(const U* x, double* y) const noexcept {
  for (const CoarseLayer& c : layers_) {
    const int s = c.s;
    const double inv_s = 1.0 / s;
    // Each coarse value is the hat-weighted sum of the fine nodes within s of it, row by row
    // in a fixed order.
#pragma omp parallel for schedule(static) num_threads(threads_)
    for (int cj = 0; cj < c.cny; ++cj)
      for (int ci = 0; ci < c.cnx; ++ci) {
        const int j0 = std::max(0, (cj - 1) * s + 1), j1 = std::min(c.ny - 1, (cj + 1) * s - 1);
        const int i0 = std::max(0, (ci - 1) * s + 1), i1 = std::min(c.nx - 1, (ci + 1) * s - 1);
        double sum = 0;
        for (int j = j0; j <= j1; ++j) {
          const U* row = x + c.fine_offset + Index(j) * c.nx;
          double line = 0;
          for (int i = i0; i <= i1; ++i) line += (1.0 - std::abs(i - ci * s) * inv_s) * row[i];
          sum += (1.0 - std::abs(j - cj * s) * inv_s) * line;
        }
        y[c.coarse_offset + Index(cj) * c.cnx + ci] = sum;
      }
  }
}

template <class T>
template <class U>
void TwoLevelPreconditioner<T>::prolong(const double* y, U* x) const noexcept {
  for (const CoarseLayer& c : layers_) {
    const int s = c.s;
    const double inv_s = 1.0 / s;
#pragma omp parallel for schedule(static) num_threads(threads_)
    for (int j = 0; j < c.ny; ++j) {
      // Between coarse rows cj and cj + 1 (a layer of one row has one coarse row).
      const int cj = c.cny > 1 ? std::min(j / s, c.cny - 2) : 0;
      const double ty = c.cny > 1 ? (j - cj * s) * inv_s : 0.0;
      U* row = x + c.fine_offset + Index(j) * c.nx;
      for (int i = 0; i < c.nx; ++i) {
        const int ci = c.cnx > 1 ? std::min(i / s, c.cnx - 2) : 0;
        const double tx = c.cnx > 1 ? (i - ci * s) * inv_s : 0.0;
        const Index k = c.coarse_offset + Index(cj) * c.cnx + ci;
        double v = (1.0 - tx) * (1.0 - ty) * y[k];
        if (c.cnx > 1) v += tx * (1.0 - ty) * y[k + 1];
        if (c.cny > 1) v += (1.0 - tx) * ty * y[k + c.cnx];
        if (c.cnx > 1 && c.cny > 1) v += tx * ty * y[k + c.cnx + 1];
        row[i] += U(v);
      }
    }
  }
}

template <class T>
void TwoLevelPreconditioner<T>::apply(ConstVecView<T> r, VecView<T> z) const noexcept {
  fd_->apply(r, z);
  // z += Z E^-1 Z^T r, with E = P^T L L^T P: the permutation, the two triangular solves in
  // place, the inverse permutation.
  restrict_values(r.data(), coarse_rhs_.data());
  permuted_.noalias() = perm_ * coarse_rhs_;
  factor_.solve_in_place(permuted_.data(), work_.data());
  coarse_rhs_.noalias() = perm_inv_ * permuted_;
  prolong(coarse_rhs_.data(), z.data());
}

template class TwoLevelPreconditioner<float>;
template class TwoLevelPreconditioner<double>;

}  // namespace tomo
