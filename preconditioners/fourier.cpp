#include "preconditioners/fourier.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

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

inline Index packed(int i, int j) { return Index(i) * (i + 1) / 2 + j; }  // j <= i

// |sum_j t_j e^{i k j}|^2 for the trapezoidal edge weights of oversampling os.
double trapezoid_symbol2(double k, int os) {
  std::complex<double> s = 0.0;
  for (int j = 0; j <= os; ++j) {
    const double t = (j == 0 || j == os ? 0.5 : 1.0) / os;
    s += t * std::exp(std::complex<double>(0.0, k * j));
  }
  return std::norm(s);
}

}  // namespace

template <class T>
FourierPreconditioner<T>::FourierPreconditioner(const SystemGeometry& g, FourierOptions options)
    : options_(options),
      threads_(options.threads > 0 ? options.threads : omp_get_max_threads()),
      layers_(g.n_layers()),
      n_(g.n_unknowns()),
      grids_(g.grids) {
  if (layers_ > 16) throw std::invalid_argument("FourierPreconditioner: at most 16 layers");
  int max_nx = 0, max_ny = 0;
  for (int l = 0; l < layers_; ++l) {
    offset_.push_back(g.layer_offset(l));
    max_nx = std::max(max_nx, g.grids[l].nx);
    max_ny = std::max(max_ny, g.grids[l].ny);
  }
  nx_ = fft_friendly_size(max_nx);
  ny_ = fft_friendly_size(max_ny);
  nxc_ = nx_ / 2 + 1;
  real_ = FftwBuffer<T>(std::size_t(layers_) * nx_ * ny_);
  spectrum_ = FftwBuffer<Complex>(std::size_t(layers_) * nxc_ * ny_);
  plan_ = std::make_unique<FftwPlan2d<T>>(nx_, ny_, layers_, real_.data(), spectrum_.data(),
                                          threads_, options_.measure);
  update(g);
}

template <class T>
void FourierPreconditioner<T>::update(const SystemGeometry& g) {
  if (g.n_layers() != layers_ || g.n_unknowns() != n_)
    throw std::invalid_argument("FourierPreconditioner::update: the grids changed; rebuild it");
  const int L = layers_;
  const int os = g.oversampling;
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

  const Index n_freq = Index(ny_) * nxc_;
  const Index tri = Index(L) * (L + 1) / 2;
  chol_.assign(std::size_t(n_freq * tri), Complex(0));
  bool failed = false;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(|| : failed)
  for (Index f = 0; f < n_freq; ++f) {
    const int p = int(f % nxc_);
    const int q = int(f / nxc_);
    const int qs = q < (ny_ + 1) / 2 ? q : q - ny_;
    const double kx = 2 * kPi * p / nx_, ky = 2 * kPi * qs / ny_;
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
    Complex* c = chol_.data() + f * tri;
    for (int i = 0; i < L; ++i)
      for (int j = 0; j <= i; ++j) c[packed(i, j)] = Complex(b[i * L + j]);
  }
  if (failed) throw std::runtime_error("FourierPreconditioner: a block is not positive definite");
}

template <class T>
void FourierPreconditioner<T>::apply(ConstVecView<T> r, VecView<T> z) const noexcept {
  const int L = layers_;
  const Index plane = Index(nx_) * ny_;
  const Index n_freq = Index(ny_) * nxc_;
  const Index tri = Index(L) * (L + 1) / 2;
  T* real = real_.data();
  Complex* spec = spectrum_.data();
  // Embed: every layer at its own origin of the periodic grid, zero elsewhere.
  std::memset(static_cast<void*>(real), 0, sizeof(T) * std::size_t(plane * L));
  for (int l = 0; l < L; ++l) {
    const Grid& g = grids_[l];
    for (int j = 0; j < g.ny; ++j)
      std::copy_n(r.data() + offset_[l] + Index(j) * g.nx, g.nx, real + l * plane + Index(j) * nx_);
  }
  plan_->forward();
  // Per frequency: solve C y = v, then C^H u = y (L x L, packed lower factor).
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (Index f = 0; f < n_freq; ++f) {
    const Complex* c = chol_.data() + f * tri;
    Complex v[16];
    for (int l = 0; l < L; ++l) v[l] = spec[l * n_freq + f];
    for (int i = 0; i < L; ++i) {
      Complex s = v[i];
      for (int k = 0; k < i; ++k) s -= c[packed(i, k)] * v[k];
      v[i] = s / c[packed(i, i)].real();
    }
    for (int i = L - 1; i >= 0; --i) {
      Complex s = v[i];
      for (int k = i + 1; k < L; ++k) s -= std::conj(c[packed(k, i)]) * v[k];
      v[i] = s / c[packed(i, i)].real();
    }
    for (int l = 0; l < L; ++l) spec[l * n_freq + f] = v[l];
  }
  plan_->inverse();
  const T scale = T(1) / static_cast<T>(plane);
  for (int l = 0; l < L; ++l) {
    const Grid& g = grids_[l];
    for (int j = 0; j < g.ny; ++j) {
      const T* src = real + l * plane + Index(j) * nx_;
      T* dst = z.data() + offset_[l] + Index(j) * g.nx;
      for (int i = 0; i < g.nx; ++i) dst[i] = src[i] * scale;
    }
  }
}

template class FourierPreconditioner<float>;
template class FourierPreconditioner<double>;

}  // namespace tomo
