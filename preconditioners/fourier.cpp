#include "preconditioners/fourier.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "preconditioners/half.hpp"

namespace tomo {

std::array<int, 2> fourier_grid(const SystemGeometry& g) {
  int max_nx = 0, max_ny = 0;
  for (const Grid& grid : g.grids()) {
    max_nx = std::max(max_nx, grid.nx);
    max_ny = std::max(max_ny, grid.ny);
  }
  return {fft_fast_size(max_nx), fft_fast_size(max_ny)};
}

namespace {

constexpr int kMaxLayers = 16;
constexpr int kLanes = 8;  // frequencies per group of the block solves

// Index of C_ik, k < i, among the strictly lower values of a row-packed triangle.
constexpr Index packed(int i, int k) { return Index(i) * (i - 1) / 2 + k; }
constexpr Index strict_triangle(int L) { return Index(L) * (L - 1) / 2; }

// Stores x as a factor value (see FactorStorage), and widens kLanes stored values to float
// (half precision: half.hpp).
inline float to_factor(float, double x) { return float(x); }
inline void widen(const float* from, float* to) { std::copy(from, from + kLanes, to); }

inline std::uint16_t to_factor(std::uint16_t, double x) { return half::encode(x); }
static_assert(kLanes == 8, "half::widen8 converts one lane group's values");
inline void widen(const std::uint16_t* from, float* to) { half::widen8(from, to); }

// The factors' layout (FourierPreconditioner::unit_ and pivot_): groups of kLanes frequencies.
constexpr Index lane_groups(Index n_freq) { return (n_freq + kLanes - 1) / kLanes; }
// The real part of the unit factor's value t (packed index) at frequency f; the imaginary part
// is kLanes further.
template <class F>
F* unit_value(F* unit, Index strict, Index f, Index t) {
  return unit + ((f / kLanes) * strict + t) * 2 * kLanes + f % kLanes;
}
inline float* pivot_value(float* pivot, int L, Index f, int l) {
  return pivot + ((f / kLanes) * L + l) * kLanes + f % kLanes;
}

// |sum_j t_j e^{i k j}|^2 for the trapezoidal edge weights of oversampling os.
double trapezoid_symbol2(double k, int os) {
  std::complex<double> s = 0.0;
  for (int j = 0; j <= os; ++j) {
    const double t = (j == 0 || j == os ? 0.5 : 1.0) / os;
    s += t * std::exp(std::complex<double>(0.0, k * j));
  }
  return std::norm(s);
}

// The block solves of apply(), for L layers: C y = v, y <- D^-2 y, then C^H u = y at every
// frequency f (spectrum of layer l at l * plane + f). kLanes neighbouring frequencies go
// through together, one per SIMD lane: one frequency's solve is a chain of dependent
// multiply-adds, too short for the processor to overlap on its own. The factors are stored
// lane by lane (see unit_ and pivot_).
template <class T, class F, int L>
void solve_groups(const F* unit, const float* pivot, std::complex<T>* spec, Index plane,
                  Index first, Index last) {
  constexpr int W = kLanes;
  constexpr Index strict = strict_triangle(L);
  for (Index group = first; group < last; ++group) {
    const F* c = unit + group * strict * 2 * W;
    const float* d = pivot + group * L * W;
    T re[L][W], im[L][W];
    for (int l = 0; l < L; ++l) {
      const T* v = reinterpret_cast<const T*>(spec + l * plane + group * W);
#pragma omp simd
      for (int w = 0; w < W; ++w) {
        re[l][w] = v[2 * w];
        im[l][w] = v[2 * w + 1];
      }
    }
    for (int i = 1; i < L; ++i)
      for (int k = 0; k < i; ++k) {  // C_ik v_k
        float mr[W], mi[W];
        widen(c + packed(i, k) * 2 * W, mr);
        widen(c + packed(i, k) * 2 * W + W, mi);
#pragma omp simd
        for (int w = 0; w < W; ++w) {
          re[i][w] -= T(mr[w]) * re[k][w] - T(mi[w]) * im[k][w];
          im[i][w] -= T(mr[w]) * im[k][w] + T(mi[w]) * re[k][w];
        }
      }
    for (int l = 0; l < L; ++l) {
#pragma omp simd
      for (int w = 0; w < W; ++w) {
        re[l][w] *= T(d[l * W + w]);
        im[l][w] *= T(d[l * W + w]);
      }
    }
    for (int i = L - 2; i >= 0; --i)
      for (int k = i + 1; k < L; ++k) {  // conj(C_ki) v_k
        float mr[W], mi[W];
        widen(c + packed(k, i) * 2 * W, mr);
        widen(c + packed(k, i) * 2 * W + W, mi);
#pragma omp simd
        for (int w = 0; w < W; ++w) {
          re[i][w] -= T(mr[w]) * re[k][w] + T(mi[w]) * im[k][w];
          im[i][w] -= T(mr[w]) * im[k][w] - T(mi[w]) * re[k][w];
        }
      }
    for (int l = 0; l < L; ++l) {
      T* v = reinterpret_cast<T*>(spec + l * plane + group * W);
#pragma omp simd
      for (int w = 0; w < W; ++w) {
        v[2 * w] = re[l][w];
        v[2 * w + 1] = im[l][w];
      }
    }
  }
}

// Every group, in contiguous runs over the threads as `split` has them (an even split for a
// team of another size), each thread's time recorded and the split updated after.
template <class T, class F, int L>
void solve_blocks(const F* unit, const float* pivot, std::complex<T>* spec, Index plane,
                  Index n_groups, int threads, AdaptiveSplit& split) {
  int team_size = 0;
#pragma omp parallel num_threads(threads)
  {
    const int team = omp_get_num_threads(), t = omp_get_thread_num();
    if (t == 0) team_size = team;
    const double start = omp_get_wtime();
    if (team == split.threads()) {
      solve_groups<T, F, L>(unit, pivot, spec, plane, split.begin(t, n_groups),
                            split.begin(t + 1, n_groups));
      split.record(t, omp_get_wtime() - start);
    } else {
      solve_groups<T, F, L>(unit, pivot, spec, plane, n_groups * t / team,
                            n_groups * (t + 1) / team);
    }
  }
  if (team_size == split.threads()) split.update(n_groups);
}

template <class T, class F, int... Ls>
constexpr auto block_solvers(std::integer_sequence<int, Ls...>) {
  return std::array{&solve_blocks<T, F, Ls + 1>...};  // entry L - 1 solves L x L blocks
}

}  // namespace

template <class T>
FourierPreconditioner<T>::FourierPreconditioner(const SystemGeometry& g, FourierOptions options)
    : options_(options),
      threads_(options.threads > 0 ? options.threads : omp_get_max_threads()),
      layers_(g.n_layers()),
      n_(g.n_unknowns()) {
  if (layers_ < 1 || layers_ > kMaxLayers)
    throw std::invalid_argument("FourierPreconditioner: " + std::to_string(layers_) +
                                " layers, expected 1 to " + std::to_string(kMaxLayers));
  std::vector<typename PaddedFft<T>::Size> sizes;
  for (int l = 0; l < layers_; ++l) {
    const Grid& grid = g.grids()[l];
    if (g.layer_offset(l) != (l == 0 ? 0 : g.layer_offset(l - 1) + g.grids()[l - 1].size()))
      throw std::logic_error("FourierPreconditioner: the layers are not stored one after another");
    sizes.push_back({grid.nx, grid.ny});
  }
  const auto [nx, ny] = fourier_grid(g);
  fft_ = std::make_unique<PaddedFft<T>>(nx, ny, std::move(sizes), threads_, options_.planning,
                                        options_.layout);
  block_split_ = AdaptiveSplit(threads_);
  if (fft_->plane() % kLanes != 0)
    throw std::logic_error("FourierPreconditioner: the spectra must hold whole frequency groups");
  factor(g);
}

template <class T>
void FourierPreconditioner<T>::factor(const SystemGeometry& g) {
  const int L = layers_;
  const int os = g.oversampling();
  const int nx = fft_->nx(), ny = fft_->ny(), nxc = fft_->nxc();
  // Per beam: weight and per-layer shift (grid units) and cone factor.
  struct Beam {
    double weight, pitch;
    std::vector<double> dx_shift, dy_shift;
  };
  std::vector<Beam> beams;
  for (int k = 0; k < g.n_offsets(); ++k)
    for (const Wfs& w : g.wfs()) {
      Beam b;
      b.weight = w.mean_weight() / (os * os);
      b.pitch = w.pitch_m;
      for (int l = 0; l < L; ++l) {
        const Layer& layer = g.layers()[l];
        const double h = layer.altitude_m;
        const double dx = g.grids()[l].dx;
        b.dx_shift.push_back(
            (h * w.star.direction.x_rad + layer.wind_x_ms * g.offset_s(k) - g.grids()[l].x0) / dx);
        b.dy_shift.push_back(
            (h * w.star.direction.y_rad + layer.wind_y_ms * g.offset_s(k) - g.grids()[l].y0) / dx);
      }
      beams.push_back(std::move(b));
    }
  std::vector<double> alpha2, eps;
  for (int l = 0; l < L; ++l) {
    const double a = laplacian_scale(g.r0_m(), g.layers()[l].cn2_fraction, g.grids()[l].dx);
    alpha2.push_back(a * a);
    eps.push_back(g.epsilon() * a * a);
  }

  const Index n_freq = Index(ny) * nxc;
  const Index strict = strict_triangle(L);
  const Index n_groups = lane_groups(n_freq);
  // The frequencies past n_freq that fill the last group get the identity.
  unit_.assign(std::size_t(n_groups * strict * 2 * kLanes), Factor(0));
  pivot_.assign(std::size_t(n_groups * L * kLanes), 1.0f);
  // The largest unit-factor value that Factor holds with room to spare.
  const double max_unit = sizeof(Factor) == 2 ? 6.0e4 : 1.0e30;
  bool failed = false, out_of_range = false;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(|| : failed, out_of_range)
  for (Index f = 0; f < n_freq; ++f) {
    const auto [p, q] = fft_->frequency(f);
    const int qs = q < (ny + 1) / 2 ? q : q - ny;
    // On the columns kx = 0 and kx = pi the half spectrum holds both k and -k; the inverse
    // real transform is symmetric only if C(-k) = conj C(k) exactly, which rounding the factors
    // would break by an ulp here and there: -k takes the conjugate of k's factor.
    const bool mirrored = (p == 0 || 2 * p == nx) && qs < 0;
    const double kx = 2 * kPi * p / nx, ky = 2 * kPi * (mirrored ? -qs : qs) / ny;
    std::vector<std::complex<double>> b(std::size_t(L) * L, 0.0), h(L);
    for (const Beam& beam : beams) {
      const double sx = std::sin(0.5 * kx * os), sy = std::sin(0.5 * ky * os);
      const double g2 =
          (4 * sx * sx * trapezoid_symbol2(ky, os) + 4 * sy * sy * trapezoid_symbol2(kx, os)) /
          (beam.pitch * beam.pitch);
      const double w = beam.weight * g2;
      for (int l = 0; l < L; ++l)
        h[l] = std::exp(std::complex<double>(0.0, kx * beam.dx_shift[l] + ky * beam.dy_shift[l]));
      for (int m = 0; m < L; ++m)
        for (int l = 0; l <= m; ++l) b[m * L + l] += w * std::conj(h[m]) * h[l];
    }
    const double sx = std::sin(0.5 * kx), sy = std::sin(0.5 * ky);
    const double lap = 4 * sx * sx + 4 * sy * sy;
    for (int l = 0; l < L; ++l) b[l * L + l] += alpha2[l] * lap * lap + eps[l];
    // Cholesky B = K K^H on the lower triangle (B_ml, m >= l), K overwriting B.
    for (int j = 0; j < L; ++j) {
      double d = b[j * L + j].real();
      for (int k = 0; k < j; ++k) d -= std::norm(b[j * L + k]);
      if (!(d > 0)) {
        failed = true;
        d = 1.0;
      }
      const double cjj = std::sqrt(d);
      b[j * L + j] = cjj;
      for (int i = j + 1; i < L; ++i) {
        std::complex<double> s = b[i * L + j];
        for (int k = 0; k < j; ++k) s -= b[i * L + k] * std::conj(b[j * L + k]);
        b[i * L + j] = s / cjj;
      }
    }
    // B = C D^2 C^H with C unit lower triangular: C_ij = K_ij / K_jj, D_j = K_jj.
    Factor* c = unit_value(unit_.data(), strict, f, 0);
    for (int i = 0; i < L; ++i) {
      for (int j = 0; j < i; ++j) {
        const std::complex<double> u = b[i * L + j] / b[j * L + j].real();
        if (!(std::abs(u.real()) < max_unit && std::abs(u.imag()) < max_unit)) out_of_range = true;
        c[packed(i, j) * 2 * kLanes] = to_factor(Factor(), u.real());
        c[packed(i, j) * 2 * kLanes + kLanes] =
            to_factor(Factor(), mirrored ? -u.imag() : u.imag());
      }
      const float pivot = float(1.0 / (b[i * L + i].real() * b[i * L + i].real()));
      if (!std::isnormal(pivot)) out_of_range = true;
      *pivot_value(pivot_.data(), L, f, i) = pivot;
    }
  }
  // Both come from the model's values (a noise or a layer weight many orders of magnitude
  // from the others), so they are the caller's to correct: std::invalid_argument.
  if (failed)
    throw std::invalid_argument(
        "FourierPreconditioner: a block is not positive definite: expected noise variances "
        "and layer weights within a few orders of magnitude of each other");
  if (out_of_range)
    throw std::invalid_argument(
        "FourierPreconditioner: a block's factors leave the range of their storage (unit "
        "values in " +
        std::to_string(sizeof(Factor) * 8) +
        "-bit floating point, pivots 1/D^2 in float): expected noise variances and layer "
        "weights within a few orders of magnitude of each other");
}

template <class T>
template <class U>
void FourierPreconditioner<T>::apply_as(ConstVecView<U> r, VecView<U> z) const noexcept {
  const int L = layers_;
  const Index plane = fft_->plane();
  const Index n_freq = Index(fft_->ny()) * fft_->nxc();
  Complex* spec = fft_->spectrum();
  fft_->forward(r.data());
  // The block solves, with L fixed at compile time so that their small loops unroll.
  static constexpr auto solvers =
      block_solvers<T, Factor>(std::make_integer_sequence<int, kMaxLayers>{});
  solvers[L - 1](unit_.data(), pivot_.data(), spec, plane, lane_groups(n_freq), threads_,
                 block_split_);
  fft_->inverse(z.data(), T(1) / static_cast<T>(Index(fft_->nx()) * fft_->ny()));
}

template class FourierPreconditioner<float>;
template class FourierPreconditioner<double>;
template void FourierPreconditioner<float>::apply_as(ConstVecView<float>,
                                                     VecView<float>) const noexcept;
template void FourierPreconditioner<float>::apply_as(ConstVecView<double>,
                                                     VecView<double>) const noexcept;
template void FourierPreconditioner<double>::apply_as(ConstVecView<double>,
                                                      VecView<double>) const noexcept;

}  // namespace tomo
