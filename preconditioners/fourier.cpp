#include "preconditioners/fourier.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace tomo {

int fft_friendly_size(int n) {
  for (int m = std::max(2, n + (n & 1));; m += 2) {
    int r = m;
    for (int p : {2, 3, 5, 7})
      while (r % p == 0) r /= p;
    if (r == 1) return m;
  }
}

namespace {

constexpr int kMaxLayers = 16;
using Factor = FourierPreconditioner<double>::Factor;
constexpr int kLanes = 8;  // frequencies per group of the block solves

constexpr Index packed(int i, int j) { return Index(i) * (i + 1) / 2 + j; }  // j <= i

// The factors' layout (FourierPreconditioner::chol_): groups of kLanes frequencies, each
// holding value by value the kLanes real parts and then the kLanes imaginary parts.
constexpr Index lane_groups(Index n_freq) { return (n_freq + kLanes - 1) / kLanes; }
// The real part of value t (packed index) of frequency f's factor; the imaginary part is
// kLanes further.
inline Factor* factor_value(Factor* chol, Index tri, Index f, Index t) {
  return chol + ((f / kLanes) * tri + t) * 2 * kLanes + f % kLanes;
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

// The block solves of apply(), for L layers: C y = v, then C^H u = y at every frequency f
// (spectrum of layer l at l * plane + f). kLanes neighbouring frequencies go through together,
// one per SIMD lane: one frequency's solve is a chain of dependent multiply-adds, too short
// for the processor to overlap on its own. The factors are stored lane by lane (see chol_).
template <class T, int L>
void solve_blocks(const Factor* chol, std::complex<T>* spec, Index plane, Index n_groups,
                  int threads) {
  constexpr int W = kLanes;
  constexpr Index tri = Index(L) * (L + 1) / 2;
#pragma omp parallel for schedule(static) num_threads(threads)
  for (Index group = 0; group < n_groups; ++group) {
    const Factor* c = chol + group * tri * 2 * W;
    // Value t of the factor: real parts at c + 2 W t, imaginary parts W further.
    auto c_re = [c](Index t) { return c + t * 2 * W; };
    auto c_im = [c](Index t) { return c + t * 2 * W + W; };
    T re[L][W], im[L][W];
    for (int l = 0; l < L; ++l) {
      const T* v = reinterpret_cast<const T*>(spec + l * plane + group * W);
#pragma omp simd
      for (int w = 0; w < W; ++w) {
        re[l][w] = v[2 * w];
        im[l][w] = v[2 * w + 1];
      }
    }
    for (int i = 0; i < L; ++i) {
      for (int k = 0; k < i; ++k) {
        const Factor* mr = c_re(packed(i, k));
        const Factor* mi = c_im(packed(i, k));
#pragma omp simd
        for (int w = 0; w < W; ++w) {
          re[i][w] -= T(mr[w]) * re[k][w] - T(mi[w]) * im[k][w];
          im[i][w] -= T(mr[w]) * im[k][w] + T(mi[w]) * re[k][w];
        }
      }
      const Factor* d = c_re(packed(i, i));
#pragma omp simd
      for (int w = 0; w < W; ++w) {
        re[i][w] *= T(d[w]);
        im[i][w] *= T(d[w]);
      }
    }
    for (int i = L - 1; i >= 0; --i) {
      for (int k = i + 1; k < L; ++k) {  // conj(C_ki) v_k
        const Factor* mr = c_re(packed(k, i));
        const Factor* mi = c_im(packed(k, i));
#pragma omp simd
        for (int w = 0; w < W; ++w) {
          re[i][w] -= T(mr[w]) * re[k][w] + T(mi[w]) * im[k][w];
          im[i][w] -= T(mr[w]) * im[k][w] - T(mi[w]) * re[k][w];
        }
      }
      const Factor* d = c_re(packed(i, i));
#pragma omp simd
      for (int w = 0; w < W; ++w) {
        re[i][w] *= T(d[w]);
        im[i][w] *= T(d[w]);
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

template <class T, int... Ls>
constexpr auto block_solvers(std::integer_sequence<int, Ls...>) {
  return std::array{&solve_blocks<T, Ls + 1>...};  // entry L - 1 solves L x L blocks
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
  int max_nx = 0, max_ny = 0;
  std::vector<typename PaddedFft<T>::Size> sizes;
  for (int l = 0; l < layers_; ++l) {
    const Grid& grid = g.grids[l];
    if (g.layer_offset(l) != (l == 0 ? 0 : g.layer_offset(l - 1) + g.grids[l - 1].size()))
      throw std::logic_error("FourierPreconditioner: the layers are not stored one after another");
    sizes.push_back({grid.nx, grid.ny});
    max_nx = std::max(max_nx, grid.nx);
    max_ny = std::max(max_ny, grid.ny);
  }
  fft_ = std::make_unique<PaddedFft<T>>(fft_friendly_size(max_nx), fft_friendly_size(max_ny),
                                        std::move(sizes), threads_, options_.measure);
  if (fft_->plane() % kLanes != 0)
    throw std::logic_error("FourierPreconditioner: the spectra must hold whole frequency groups");
  update(g);
}

template <class T>
void FourierPreconditioner<T>::update(const SystemGeometry& g) {
  if (g.n_layers() != layers_ || g.n_unknowns() != n_)
    throw std::invalid_argument("FourierPreconditioner::update: the grids changed; rebuild it");
  const int L = layers_;
  const int os = g.oversampling;
  const int nx = fft_->nx(), ny = fft_->ny(), nxc = fft_->nxc();
  // Per beam: weight and per-layer shift (grid units) and cone factor.
  struct Beam {
    double weight, pitch;
    std::vector<double> dx_shift, dy_shift;
  };
  std::vector<Beam> beams;
  for (int k = 0; k < g.n_offsets(); ++k)
    for (const Wfs& w : g.wfs) {
      Beam b;
      b.weight = 1.0 / (w.noise.sigma_rad * w.noise.sigma_rad) / (os * os);
      b.pitch = w.pitch_m;
      for (int l = 0; l < L; ++l) {
        const Layer& layer = g.layers[l];
        const double h = layer.altitude_m;
        const double dx = g.grids[l].dx;
        b.dx_shift.push_back((h * w.star.direction.x_rad + layer.wind_x_ms * g.offset_s(k) -
                              g.grids[l].x0) / dx);
        b.dy_shift.push_back((h * w.star.direction.y_rad + layer.wind_y_ms * g.offset_s(k) -
                              g.grids[l].y0) / dx);

      }
      beams.push_back(std::move(b));
    }
  std::vector<double> alpha2, eps;
  for (int l = 0; l < L; ++l) {
    const double a = laplacian_scale(g.r0_m, g.layers[l].cn2_fraction, g.grids[l].dx);
    alpha2.push_back(a * a);
    eps.push_back(g.epsilon * a * a);
  }

  const Index n_freq = Index(ny) * nxc;
  const Index tri = Index(L) * (L + 1) / 2;
  const Index n_groups = lane_groups(n_freq);
  // The frequencies past n_freq that fill the last group get the identity.
  chol_.assign(std::size_t(n_groups * tri * 2 * kLanes), Factor(0));
  for (Index f = n_freq; f < n_groups * kLanes; ++f)
    for (int i = 0; i < L; ++i) *factor_value(chol_.data(), tri, f, packed(i, i)) = 1;
  bool failed = false;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(|| : failed)
  for (Index f = 0; f < n_freq; ++f) {
    const int p = int(f % nxc);
    const int q = int(f / nxc);
    const int qs = q < (ny + 1) / 2 ? q : q - ny;
    // On the columns kx = 0 and kx = pi the half spectrum holds both k and -k; the inverse
    // real transform is symmetric only if C(-k) = conj C(k) exactly, which rounding the factors
    // to float would break by an ulp here and there: -k takes the conjugate of k's factor.
    const bool mirrored = (p == 0 || 2 * p == nx) && qs < 0;
    const double kx = 2 * kPi * p / nx, ky = 2 * kPi * (mirrored ? -qs : qs) / ny;
    std::vector<std::complex<double>> b(std::size_t(L) * L, 0.0), h(L);
    for (const Beam& beam : beams) {
      const double sx = std::sin(0.5 * kx * os), sy = std::sin(0.5 * ky * os);
      const double g2 = (4 * sx * sx * trapezoid_symbol2(ky, os) +
                         4 * sy * sy * trapezoid_symbol2(kx, os)) /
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
    // Cholesky B = C C^H on the lower triangle (B_ml, m >= l).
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
    Factor* c = factor_value(chol_.data(), tri, f, 0);
    for (int i = 0; i < L; ++i) {
      for (int j = 0; j < i; ++j) {
        c[packed(i, j) * 2 * kLanes] = Factor(b[i * L + j].real());
        c[packed(i, j) * 2 * kLanes + kLanes] = Factor(mirrored ? -b[i * L + j].imag()
                                                                 : b[i * L + j].imag());
      }
      c[packed(i, i) * 2 * kLanes] = Factor(1.0 / b[i * L + i].real());
    }
  }
  if (failed) throw std::runtime_error("FourierPreconditioner: a block is not positive definite");
}

template <class T>
void FourierPreconditioner<T>::apply(ConstVecView<T> r, VecView<T> z) const noexcept {
  const int L = layers_;
  const Index plane = fft_->plane();
  const Index n_freq = Index(fft_->ny()) * fft_->nxc();
  Complex* spec = fft_->spectrum();
  fft_->forward(r.data());
  // The block solves, with L fixed at compile time so that their small loops unroll.
  static constexpr auto solvers = block_solvers<T>(std::make_integer_sequence<int, kMaxLayers>{});
  solvers[L - 1](chol_.data(), spec, plane, lane_groups(n_freq), threads_);
  fft_->inverse(z.data(), T(1) / static_cast<T>(Index(fft_->nx()) * fft_->ny()));
}

template class FourierPreconditioner<float>;
template class FourierPreconditioner<double>;

}  // namespace tomo
