// Preconditioned conjugate gradient over caller-owned scratch (no allocation inside).
//
//   r0 = b - A x0,  z0 = M^-1 r0,  p0 = z0
//   alpha_k = (r_k . z_k) / (p_k . A p_k)
//   x_{k+1} = x_k + alpha_k p_k,   r_{k+1} = r_k - alpha_k A p_k
//   z_{k+1} = M^-1 r_{k+1},  beta_k = (r_{k+1} . z_{k+1}) / (r_k . z_k),  p_{k+1} = z_{k+1} + beta_k p_k
//
// Two modes: tolerance (rel_tolerance > 0: stop when ||r|| / ||b|| <= tol, with the true
// residual b - A x recomputed every true_residual_period iterations) and fixed count
// (rel_tolerance = 0: exactly max_iterations iterations, the real-time mode, computing no norm
// beyond the two inner products the recurrence needs). Warm start is the contract: x holds the
// initial guess on entry. The iteration works on a copy; x is written only when the solve
// ends without breakdown, so a NaN or a loss of positive curvature leaves the caller's
// previous solution intact and is reported in the summary.
// Per iteration: one A apply, one M^-1 apply, 2 inner products (3 with tolerance), 3 axpys
// (two of them fused), the vector work parallel over PcgOptions::threads, as are the copies,
// the first residual and the final finiteness check of a solve. The first iteration's two
// inner products (r0 . z0 and p0 . A p0, with p0 = z0) share one pass.
#pragma once

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>
#include <utility>
#include <vector>

#include "operators/linear_operator.hpp"

namespace tomo {

enum class PcgStatus {
  kConverged,       // tolerance reached (or b = 0)
  kIterationLimit,  // ran max_iterations (the normal end in fixed-count mode)
  kBreakdown,       // p . A p <= 0: A (or M^-1) is not positive definite
  kNonFinite,       // NaN or Inf met in an inner product; x untouched
  kImplausible,     // the solution's rms exceeds PcgOptions::max_rms; x untouched
};

const char* to_string(PcgStatus s);

struct PcgOptions {
  int max_iterations = 20;
  int threads = 0;                // vector updates and inner products (0: OpenMP's default)
  double rel_tolerance = 0.0;     // 0: fixed count, no norms
  int true_residual_period = 50;  // tolerance mode: recompute r = b - A x this often
  bool residual_given = false;    // ws.r holds b - A x on entry (saves the first A apply)
  double max_rms = 0.0;           // > 0: a solution of larger rms is refused (kImplausible)
  // Leave a sound solution in ws.x, and x as it was (a caller that swaps ws.x in saves the
  // copy).
  bool solution_in_workspace = false;
};

struct PcgSummary {
  int iterations = 0;
  double rel_residual = std::numeric_limits<double>::quiet_NaN();  // tolerance mode only
  PcgStatus status = PcgStatus::kIterationLimit;
  [[nodiscard]] bool ok() const {
    return status == PcgStatus::kConverged || status == PcgStatus::kIterationLimit;
  }
};

namespace detail {
// The vector kernels work on fixed blocks; an inner product adds its blocks' partial sums in
// block order, so every result is independent of the thread count.
inline constexpr Index kBlock = 4096;
inline Index blocks(Index n) { return (n + kBlock - 1) / kBlock; }
}  // namespace detail

template <class T>
struct PcgWorkspace {
  explicit PcgWorkspace(Index n)
      : x(n),
        r(n),
        z(n),
        p(n),
        q(n),
        partial(std::size_t(detail::blocks(n))),
        partial2(std::size_t(detail::blocks(n))) {}
  Vec<T> x, r, z, p, q;
  std::vector<double> partial, partial2;  // one partial inner product per block
  // When not null, a sound solve also writes b - r there, r the residual it ends with (A x up
  // to rounding: a caller's carried A x), in the pass of the last update where there is one;
  // a solve that is not sound may have written it too.
  Vec<T>* b_minus_r = nullptr;
};

namespace detail {

// The first nb partial sums (all of them by default), in block order.
inline double sum(const std::vector<double>& partial, Index nb = -1) {
  if (nb < 0) nb = Index(partial.size());
  double s = 0.0;
  for (Index k = 0; k < nb; ++k) s += partial[std::size_t(k)];
  return s;
}

// sum_i a_i b_i, in double across blocks.
template <class T>
double dot(const Vec<T>& a, const Vec<T>& b, std::vector<double>& partial, int threads) {
  const Index n = a.size(), nb = blocks(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index k = 0; k < nb; ++k) {
    const Index i = k * kBlock, m = std::min(kBlock, n - i);
    partial[std::size_t(k)] = static_cast<double>(a.segment(i, m).dot(b.segment(i, m)));
  }
  return sum(partial, nb);
}

// a . b and c . d (the blocks' partial sums in partial_ab and partial_cd), in one pass.
template <class T>
std::pair<double, double> dot2(const Vec<T>& a, const Vec<T>& b, const Vec<T>& c, const Vec<T>& d,
                               std::vector<double>& partial_ab, std::vector<double>& partial_cd,
                               int threads) {
  const Index n = a.size(), nb = blocks(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index k = 0; k < nb; ++k) {
    const Index i = k * kBlock, m = std::min(kBlock, n - i);
    partial_ab[std::size_t(k)] = static_cast<double>(a.segment(i, m).dot(b.segment(i, m)));
    partial_cd[std::size_t(k)] = static_cast<double>(c.segment(i, m).dot(d.segment(i, m)));
  }
  return {sum(partial_ab, nb), sum(partial_cd, nb)};
}

// x = from + alpha p and r -= alpha q, in one pass (from: x itself, or the start x0 in the
// first iteration, which so saves a copy). xx_partial, when given: the blocks' x . x after
// the update, as dot's (the last iteration's, which so saves a pass). b_minus_r, when given:
// b - r after the update, as residual(b, r, *b_minus_r) would write it.
template <class T, class From, class B = Vec<T>>
void update_iterate(T alpha, const Vec<T>& p, const Vec<T>& q, const From& from, Vec<T>& x,
                    Vec<T>& r, int threads, std::vector<double>* xx_partial = nullptr,
                    const B* b = nullptr, Vec<T>* b_minus_r = nullptr) {
  const Index n = x.size(), nb = blocks(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index k = 0; k < nb; ++k) {
    const Index i = k * kBlock, m = std::min(kBlock, n - i);
    x.segment(i, m) = from.segment(i, m) + alpha * p.segment(i, m);
    r.segment(i, m) -= alpha * q.segment(i, m);
    if (xx_partial != nullptr)
      (*xx_partial)[std::size_t(k)] = static_cast<double>(x.segment(i, m).dot(x.segment(i, m)));
    if (b_minus_r != nullptr) b_minus_r->segment(i, m) = b->segment(i, m) - r.segment(i, m);
  }
}

// p = z + beta p.
template <class T>
void update_direction(T beta, const Vec<T>& z, Vec<T>& p, int threads) {
  const Index n = p.size(), nb = blocks(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index k = 0; k < nb; ++k) {
    const Index i = k * kBlock, m = std::min(kBlock, n - i);
    p.segment(i, m) = z.segment(i, m) + beta * p.segment(i, m);
  }
}

// out = in (an exact copy, parallel: on the ELT grids a vector is megabytes).
template <class In, class Out>
void copy(const In& in, Out& out, int threads) {
  eigen_assert(out.size() == in.size());
  const Index n = in.size(), nb = blocks(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index k = 0; k < nb; ++k) {
    const Index i = k * kBlock, m = std::min(kBlock, n - i);
    out.segment(i, m) = in.segment(i, m);
  }
}

// r = b - q.
template <class B, class T>
void residual(const B& b, const Vec<T>& q, Vec<T>& r, int threads) {
  const Index n = r.size(), nb = blocks(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index k = 0; k < nb; ++k) {
    const Index i = k * kBlock, m = std::min(kBlock, n - i);
    r.segment(i, m) = b.segment(i, m) - q.segment(i, m);
  }
}

}  // namespace detail

// Called after every iteration with (iterations done, current iterate); the default does
// nothing and costs nothing. Studies use it to record the error per iteration.
struct NoObserver {
  template <class V>
  void operator()(int, const V&) const noexcept {}
};

template <LinearOperator Op, LinearOperator Precond, class Observer = NoObserver>
PcgSummary solve_pcg(const Op& a, const Precond& m_inv, ConstVecView<typename Op::Scalar> b,
                     VecView<typename Op::Scalar> x, PcgWorkspace<typename Op::Scalar>& ws,
                     const PcgOptions& options, Observer&& observe = {}) noexcept {
  using T = typename Op::Scalar;
  const int threads = options.threads > 0 ? options.threads : omp_get_max_threads();
  auto dot = [&](const Vec<T>& u, const Vec<T>& v) {
    return detail::dot(u, v, ws.partial, threads);
  };
  PcgSummary summary;
  const bool tolerance_mode = options.rel_tolerance > 0.0;
  // The iterate is x (the caller's start) until the first update writes ws.x.
  bool moved = false;
  // r = b - A x (skipping A when the caller gave it, or when the start is zero)
  if (options.residual_given) {
    // ws.r is the caller's
  } else if ((x.array() == T(0)).all()) {
    detail::copy(b, ws.r, threads);
  } else {
    a.apply(x, ws.q);
    detail::residual(b, ws.q, ws.r, threads);
  }
  double b_norm = 0.0;
  if (tolerance_mode) {
    b_norm = std::sqrt(static_cast<double>(b.squaredNorm()));
    if (!std::isfinite(b_norm)) {
      summary.status = PcgStatus::kNonFinite;
      return summary;
    }
    if (b_norm == 0.0) {
      x.setZero();
      if (options.solution_in_workspace) ws.x.setZero();
      if (ws.b_minus_r != nullptr) ws.b_minus_r->setZero();  // A 0
      summary.rel_residual = 0.0;
      summary.status = PcgStatus::kConverged;
      return summary;
    }
    summary.rel_residual = std::sqrt(dot(ws.r, ws.r)) / b_norm;
    if (summary.rel_residual <= options.rel_tolerance) {
      if (options.solution_in_workspace) detail::copy(x, ws.x, threads);
      if (ws.b_minus_r != nullptr) detail::residual(b, ws.r, *ws.b_minus_r, threads);
      summary.status = PcgStatus::kConverged;
      return summary;
    }
  }
  m_inv.apply(ws.r, ws.p);                               // the first direction is z = M^-1 r itself
  double rz = 0.0;                                       // r . z, with the first p . A p below
  double xx = std::numeric_limits<double>::quiet_NaN();  // x . x of the solution, once known
  bool bmr_written = false;                              // ws.b_minus_r, by the last update
  for (int k = 0; k < options.max_iterations; ++k) {
    a.apply(ws.p, ws.q);  // q = A p
    double pq = 0.0;      // p . A p
    if (k == 0)
      std::tie(rz, pq) = detail::dot2(ws.r, ws.p, ws.p, ws.q, ws.partial, ws.partial2, threads);
    else
      pq = dot(ws.p, ws.q);
    if (!std::isfinite(pq) || !std::isfinite(rz)) {
      summary.status = PcgStatus::kNonFinite;
      return summary;
    }
    if (pq <= 0.0) {
      if (rz == 0.0) break;  // exact solution reached: r = 0
      summary.status = PcgStatus::kBreakdown;
      return summary;
    }
    const T alpha = static_cast<T>(rz / pq);
    // x += alpha p, r -= alpha A p; in the last fixed-count iteration also x . x
    const bool last = !tolerance_mode && k + 1 == options.max_iterations;
    std::vector<double>* xx_partial = last ? &ws.partial : nullptr;
    Vec<T>* bmr = last ? ws.b_minus_r : nullptr;
    if (moved)
      detail::update_iterate(alpha, ws.p, ws.q, ws.x, ws.x, ws.r, threads, xx_partial, &b, bmr);
    else
      detail::update_iterate(alpha, ws.p, ws.q, x, ws.x, ws.r, threads, xx_partial, &b, bmr);
    moved = true;
    bmr_written = bmr != nullptr;
    if (last) xx = detail::sum(ws.partial);
    summary.iterations = k + 1;
    observe(k + 1, ws.x);
    if (tolerance_mode) {
      if (options.true_residual_period > 0 && (k + 1) % options.true_residual_period == 0) {
        a.apply(ws.x, ws.q);
        detail::residual(b, ws.q, ws.r, threads);  // r = b - A x, against drift
      }
      summary.rel_residual = std::sqrt(dot(ws.r, ws.r)) / b_norm;
      if (!std::isfinite(summary.rel_residual)) {
        summary.status = PcgStatus::kNonFinite;
        return summary;
      }
      if (summary.rel_residual <= options.rel_tolerance) {
        summary.status = PcgStatus::kConverged;
        break;
      }
    }
    if (k + 1 == options.max_iterations) break;  // no use preparing a direction not taken
    m_inv.apply(ws.r, ws.z);                     // z = M^-1 r
    const double rz_next = dot(ws.r, ws.z);
    const T beta = static_cast<T>(rz_next / rz);
    rz = rz_next;
    detail::update_direction(beta, ws.z, ws.p, threads);  // p = z + beta p
  }
  if (!moved) detail::copy(x, ws.x, threads);  // no step taken: the start stands
  // One pass for both checks: the sum of squares is not finite when an element is not (or
  // when it overflows, which no plausible solution does); the last fixed-count update gave it.
  if (std::isnan(xx)) xx = dot(ws.x, ws.x);
  if (!std::isfinite(xx)) {
    summary.status = PcgStatus::kNonFinite;
    return summary;
  }
  if (options.max_rms > 0.0 && xx > options.max_rms * options.max_rms * double(ws.x.size())) {
    summary.status = PcgStatus::kImplausible;
    return summary;
  }
  if (!options.solution_in_workspace) detail::copy(ws.x, x, threads);
  if (ws.b_minus_r != nullptr && !bmr_written) detail::residual(b, ws.r, *ws.b_minus_r, threads);
  return summary;
}

inline const char* to_string(PcgStatus s) {
  switch (s) {
    case PcgStatus::kConverged: return "converged";
    case PcgStatus::kIterationLimit: return "iteration_limit";
    case PcgStatus::kBreakdown: return "breakdown";
    case PcgStatus::kNonFinite: return "non_finite";
    case PcgStatus::kImplausible: return "implausible";
  }
  return "unknown";
}

}  // namespace tomo
