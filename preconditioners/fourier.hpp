// Fourier-domain preconditioner (FDPCG; Yang, Vogel and Ellerbroek, Appl. Opt. 45, 5281, 2006).
//
// Every layer is embedded, at its own origin, in a common periodic grid of nx x ny nodes of
// spacing dx (zero padding; nx, ny the smallest FFT-friendly sizes >= the largest layer).
// On that grid each term of A is approximately a convolution, so at each spatial frequency
// k = 2 pi (p/nx, q/ny) A becomes an L x L Hermitian block:
//
//   B(k)_ml = sum_beams  w_b |G(k)|^2 / os^2  conj(h_bm(k)) h_bl(k)
//             + delta_ml [ alpha_l^2 (4 sin^2(kx/2) + 4 sin^2(ky/2))^2 + eps_l ]
//
//   h_bl(k) = exp(i k . delta_bl),  delta_bl = (h_l theta_w + v_l tau - origin_l) / dx_l
//
// w_b = 1/sigma_w^2; |G(k)|^2 the symbol of the subaperture-averaged gradient
// ((1/d^2)[4 sin^2(kx os/2) |T(ky)|^2 + 4 sin^2(ky os/2) |T(kx)|^2], T the trapezoidal edge
// weights); the layer shifts towards each guide star and the frozen-flow shifts v_l tau of the
// past frames are the phase factors, so multi time-step terms cost nothing extra per apply.
// The half spectrum (kx = 2 pi p / nx, 0 <= p <= nx/2; ky signed) holds, on its columns
// kx = 0 and pi, both k and -k: there the negative ky take conj B(kx, -ky) = B(-kx, ky), so
// that the two are exactly conjugate, as a real inverse transform needs. At kx = pi that is
// B(-pi, ky), which equals B(pi, ky) only when every shift is a whole number of grid steps.
//
// Approximations (docs/solver.md measures what each costs in iterations):
//  - aperture mask: the measurements are taken to cover the whole periodic grid (with the
//    weight of a valid subaperture); the finite footprints are ignored;
//  - cone effect: a footprint scaled by (1 - h/H) is not a shift. In cone coordinates
//    (SystemGeometry::cone_range_m, layer spacing dx (1 - h_l/H)) an LGS at that range samples
//    every layer with unit step in index units, so its beams are exact shifts; any other beam
//    (NGS, LGS at another range, plain grids) has its scaling ignored;
//  - aliasing: with os > 1 the gradient is evaluated every os nodes; the aliased frequencies
//    it couples are ignored and the decimation counts as a factor 1/os^2 (blocks of L, not
//    L os^2);
//  - the graph Laplacian's free edges become periodic, and the layers' zero padding is
//    treated as unknowns.

//
// M^-1 = P^T F^-1 B^-1 F P (P: embedding, F: 2-D FFT of every layer). Set-up (the constructor)
// factors each B(k) as C D^2 C^H (C unit lower triangular) once per geometry, profile, wind or
// noise change, and rounds the factors for storage; M^-1 applies the exact inverse of the
// rounded C D^2 C^H, which is Hermitian positive definite whatever the rounding (positive
// pivots), so M^-1 is symmetric positive definite. Apply is the forward and inverse
// transforms of every layer (PaddedFft: plans made once, the padding rows pruned) and, per
// frequency, two unit triangular solves around a diagonal scaling, with no allocation.
#pragma once

#include <array>
#include <complex>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "core/adaptive_split.hpp"
#include "core/geometry.hpp"
#include "fft/fft_size.hpp"
#include "fft/padded_fft.hpp"
#include "operators/laplacian.hpp"

namespace tomo {

struct FourierOptions {
  int threads = 0;       // OpenMP and FFTW threads (0: OpenMP's default)
  FftPlanning planning;  // FFTW_ESTIMATE by default (fftw_plan.hpp); measured plans are
                         // faster on the large grids and change little on the small ones
                         // (bench/RESULTS.md)
  SpectrumLayout layout = SpectrumLayout::automatic;  // how the spectra are stored (padded_fft.hpp)
};

// The common periodic grid of the preconditioner for a geometry, {nx, ny}: the sizes that
// hold its largest layer and whose estimated FFTW plans are fast (fft_fast_size).
std::array<int, 2> fourier_grid(const SystemGeometry& g);

// The storage of the block factors' unit (off-diagonal) values, one precision below the
// working one: for float, IEEE half precision (its bits in a uint16_t; widened by the x86
// F16C instruction where the build has it, by integer operations otherwise, with the same
// results); for double, float.
template <class T>
struct FactorStorage {
  using type = float;
};
template <>
struct FactorStorage<float> {
  using type = std::uint16_t;
};

template <class T>
class FourierPreconditioner {
 public:
  using Scalar = T;
  using Complex = std::complex<T>;
  using Factor = typename FactorStorage<T>::type;
  explicit FourierPreconditioner(const SystemGeometry& g, FourierOptions options = {});
  FourierPreconditioner(const FourierPreconditioner&) = delete;
  FourierPreconditioner& operator=(const FourierPreconditioner&) = delete;

  [[nodiscard]] Index rows() const { return n_; }
  [[nodiscard]] Index cols() const { return n_; }
  [[nodiscard]] int fft_nx() const { return fft_->nx(); }
  [[nodiscard]] int fft_ny() const { return fft_->ny(); }
  // Bytes held: the transforms' buffers and the block factors.
  [[nodiscard]] std::size_t memory_bytes() const {
    return fft_->memory_bytes() + sizeof(Factor) * unit_.size() + sizeof(float) * pivot_.size();
  }

  void apply(ConstVecView<T> r, VecView<T> z) const noexcept { apply_as<T>(r, z); }
  void apply_adjoint(ConstVecView<T> r, VecView<T> z) const noexcept { apply(r, z); }
  // The same on vectors of precision U (T, or double): r is rounded to T and z widened from
  // it where they are copied into and out of the transforms (PaddedFft), with no extra pass.
  template <class U>
  void apply_as(ConstVecView<U> r, VecView<U> z) const noexcept;
  // The block solves' shares of the threads (for tests and for a caller that knows its
  // threads' speeds; the apply moves them on from there). False, changing nothing, unless
  // there are threads() positive shares.
  bool set_block_shares(const std::vector<double>& shares) {
    return block_split_.set_shares(shares);
  }
  [[nodiscard]] const std::vector<double>& block_shares() const { return block_split_.shares(); }

 private:
  // Forms and factors every block B(k) for the geometry's winds, Cn2 fractions and noise.
  void factor(const SystemGeometry& g);

  FourierOptions options_;
  int threads_ = 1;
  int layers_ = 0;
  Index n_ = 0;
  std::unique_ptr<PaddedFft<T>> fft_;  // every layer at its origin of the common periodic grid
  // Every B(k) as C D^2 C^H (C unit lower triangular, D real diagonal). Frequency
  // f = q * nxc + p is lane f % 8 of group f / 8.
  //  - unit_: the strictly lower values of C, L (L-1)/2 per frequency, in packed row order; a
  //    group stores, value by value, the 8 real parts and then the 8 imaginary parts;
  //  - pivot_: 1 / D^2, L per frequency; a group stores, layer by layer, 8 values.
  // M^-1 is then the exact inverse, applied in T, of the SPD matrix C D^2 C^H of the rounded
  // values, whatever their precision: a preconditioner changes the convergence rate, not the
  // solution. The unit values are stored one precision below the working one (FactorStorage):
  // they were the largest stream of an apply, and with a unit diagonal their range needs no
  // scaling (the constructor throws if a unit value or a pivot leaves its type's range).
  std::vector<Factor> unit_;
  std::vector<float> pivot_;
  // The block solves' lane groups over the threads, following their measured speeds (an
  // apply's own state: one apply at a time, as the transforms' buffers require anyway).
  mutable AdaptiveSplit block_split_{1};
};

// The Fourier preconditioner in float for a solver in double: the transforms, spectra and
// block solves (half-precision unit factors) of FourierPreconditioner<float>, the double
// vectors rounded and widened at the copies in and out. M^-1 r is then linear in r only to
// float rounding, which PCG tolerates: it converges to the double solution, as A and the
// iterations are double (tests/engine/pcg_test.cpp: to a relative residual of 1e-13, matching
// the dense solves; such tolerances take more iterations, docs/solver.md), and on
// elt_8lgs_ring300 an apply costs what the float one does (bench/RESULTS.md).
class FourierPreconditionerInFloat {
 public:
  using Scalar = double;
  explicit FourierPreconditionerInFloat(const SystemGeometry& g, FourierOptions options = {})
      : inner_(g, std::move(options)) {}
  [[nodiscard]] Index rows() const { return inner_.rows(); }
  [[nodiscard]] Index cols() const { return inner_.cols(); }
  [[nodiscard]] std::size_t memory_bytes() const { return inner_.memory_bytes(); }
  void apply(ConstVecView<double> r, VecView<double> z) const noexcept {
    inner_.apply_as<double>(r, z);
  }
  void apply_adjoint(ConstVecView<double> r, VecView<double> z) const noexcept { apply(r, z); }

 private:
  FourierPreconditioner<float> inner_;
};

}  // namespace tomo
