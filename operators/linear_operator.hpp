// The one concept for everything the solver applies: operators, the normal operator and the
// preconditioners. An operator maps its domain (cols() values) to its range (rows() values)
// over caller-owned buffers; apply and apply_adjoint overwrite `out` and never allocate.
#pragma once

#include <concepts>

#include "core/types.hpp"

namespace tomo {

template <class Op>
concept LinearOperator = requires(const Op& op, ConstVecView<typename Op::Scalar> in,
                                  VecView<typename Op::Scalar> out) {
  typename Op::Scalar;
  { op.rows() } -> std::same_as<Index>;
  { op.cols() } -> std::same_as<Index>;
  // The implementations are noexcept; the concept cannot say so, since passing an Eigen::Ref
  // by value is itself not noexcept.
  op.apply(in, out);          // out = A in
  op.apply_adjoint(in, out);  // out = A^T in
};

// Writes an operator out as a dense matrix, column by column (small cases only).
template <LinearOperator Op>
Mat<typename Op::Scalar> to_dense(const Op& op) {
  using T = typename Op::Scalar;
  Mat<T> a(op.rows(), op.cols());
  Vec<T> e = Vec<T>::Zero(op.cols());
  Vec<T> col(op.rows());
  for (Index j = 0; j < op.cols(); ++j) {
    e[j] = T(1);
    op.apply(e, col);
    a.col(j) = col;
    e[j] = T(0);
  }
  return a;
}

// The adjoint written out densely, by applying apply_adjoint to unit vectors.
template <LinearOperator Op>
Mat<typename Op::Scalar> to_dense_adjoint(const Op& op) {
  using T = typename Op::Scalar;
  Mat<T> a(op.cols(), op.rows());
  Vec<T> e = Vec<T>::Zero(op.rows());
  Vec<T> col(op.cols());
  for (Index j = 0; j < op.rows(); ++j) {
    e[j] = T(1);
    op.apply_adjoint(e, col);
    a.col(j) = col;
    e[j] = T(0);
  }
  return a;
}

}  // namespace tomo
