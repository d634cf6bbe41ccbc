// The dot-product (adjoint) test: |<A u, v> - <u, A^T v>| relative to ||A u|| ||v||, on seeded
// random vectors. Relative to the norms, not to <Au, v> itself, which may be near zero.
#pragma once

#include <random>

#include "operators/linear_operator.hpp"

namespace tomo::test {

template <class T>
Vec<T> random_vector(Index n, unsigned seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> normal;
  Vec<T> v(n);
  for (Index i = 0; i < n; ++i) v[i] = static_cast<T>(normal(gen));
  return v;
}

template <LinearOperator Op>
double dot_test_mismatch(const Op& op, unsigned seed = 1) {
  using T = typename Op::Scalar;
  const Vec<T> u = random_vector<T>(op.cols(), seed);
  const Vec<T> v = random_vector<T>(op.rows(), seed + 1000);
  Vec<T> au(op.rows()), atv(op.cols());
  op.apply(u, au);
  op.apply_adjoint(v, atv);
  const double lhs = au.template cast<double>().dot(v.template cast<double>());
  const double rhs = u.template cast<double>().dot(atv.template cast<double>());
  const double scale = au.template cast<double>().norm() * v.template cast<double>().norm();
  return std::abs(lhs - rhs) / scale;
}

template <class T>
constexpr double dot_tolerance() {
  return sizeof(T) == sizeof(double) ? 1e-12 : 1e-5;
}

}  // namespace tomo::test
