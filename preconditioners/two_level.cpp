#include "preconditioners/two_level.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace tomo {

namespace {

// Coarse nodes along an axis of n fine nodes, at every s-th: 0, s, 2s, ... up to the first at
// or past n - 1 (so every fine node lies between two coarse ones).
int coarse_count(int n, int s) { return n <= 1 ? 1 : (n - 1 + s - 1) / s + 1; }

}  // namespace

template <class T>
TwoLevelPreconditioner<T>::TwoLevelPreconditioner(const SystemGeometry& g,
                                                  const NormalOperator<T>& a, int coarse_spacing,
                                                  FourierOptions fourier,
                                                  const std::vector<int>& layer_spacings)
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
  // E = Z^T A Z, column by column, in double whatever T (for float, from a double operator
  // with the geometry's weights, every beam active: what `a` holds at set-up), so that the
  // factor does not depend on float rounding of the large data terms (an E formed from the
  // float A gave the same warm-started errors on elt_8lgs_wide multi, to 2-3 digits). Its lower
  // triangle is kept (E is symmetric to rounding).
  std::unique_ptr<NormalOperator<double>> own;
  const NormalOperator<double>* ad = nullptr;
  if constexpr (std::is_same_v<T, double>) {
    ad = &a;
  } else {
    own = std::make_unique<NormalOperator<double>>(g, threads_);
    ad = own.get();
  }
  std::vector<Eigen::Triplet<double>> entries;
  Vec<double> unit = Vec<double>::Zero(coarse_n_), col(coarse_n_);
  Vec<double> fine(n_), afine(n_);
  for (Index c = 0; c < coarse_n_; ++c) {
    unit[c] = 1.0;
    fine.setZero();
    prolong(unit.data(), fine.data());
    ad->apply(fine, afine);
    restrict_values(afine.data(), col.data());
    unit[c] = 0.0;
    for (Index i = c; i < coarse_n_; ++i)
      if (col[i] != 0.0) entries.emplace_back(i, c, col[i]);
  }
  Eigen::SparseMatrix<double> e(coarse_n_, coarse_n_);
  e.setFromTriplets(entries.begin(), entries.end());
  coarse_nonzeros_ = 2 * e.nonZeros() - coarse_n_;
  factor_.compute(e.selfadjointView<Eigen::Lower>());
  if (factor_.info() != Eigen::Success)
    throw std::runtime_error("TwoLevelPreconditioner: the coarse operator Z^T A Z (" +
                             std::to_string(coarse_n_) + " coarse nodes) is not positive definite");
  coarse_rhs_.resize(coarse_n_);
  permuted_.resize(coarse_n_);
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
  // z += Z E^-1 Z^T r, with E = P^T L L^T P: the permutation, two sparse triangular solves in
  // place, the inverse permutation.
  restrict_values(r.data(), coarse_rhs_.data());
  permuted_.noalias() = factor_.permutationP() * coarse_rhs_;
  factor_.matrixL().solveInPlace(permuted_);
  factor_.matrixU().solveInPlace(permuted_);
  coarse_rhs_.noalias() = factor_.permutationPinv() * permuted_;
  prolong(coarse_rhs_.data(), z.data());
}

template class TwoLevelPreconditioner<float>;
template class TwoLevelPreconditioner<double>;

}  // namespace tomo
