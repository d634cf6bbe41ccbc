#include "sim/phase_screen.hpp"

#include <fftw3.h>

#include <cmath>
#include <complex>
#include <stdexcept>

#include "core/turbulence.hpp"
#include "core/types.hpp"
#include "fft/fftw_plan.hpp"

namespace tomo::sim {

std::uint64_t mix_seed(std::uint64_t a, std::uint64_t b) {
  // splitmix64 finaliser applied to a combination of the two words.
  std::uint64_t z = a + 0x9E3779B97F4A7C15ull * (b + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

double NormalGenerator::operator()() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  // Uniforms on (0, 1] and [0, 1) from the top 53 bits.
  constexpr double kScale = 1.0 / 9007199254740992.0;  // 2^-53
  const double u1 = (static_cast<double>(engine_() >> 11) + 1.0) * kScale;
  const double u2 = static_cast<double>(engine_() >> 11) * kScale;
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double a = 2.0 * kPi * u2;
  spare_ = r * std::sin(a);
  has_spare_ = true;
  return r * std::cos(a);
}

double PhaseScreen::sample(double x, double y) const {
  const double u = x / dx;
  const double v = y / dx;
  const double fu = std::floor(u);
  const double fv = std::floor(v);
  const double wu = u - fu;
  const double wv = v - fv;
  const auto nn = static_cast<long long>(n);
  long long i0 = static_cast<long long>(fu) % nn;
  long long j0 = static_cast<long long>(fv) % nn;
  if (i0 < 0) i0 += nn;
  if (j0 < 0) j0 += nn;
  const long long i1 = i0 + 1 == nn ? 0 : i0 + 1;
  const long long j1 = j0 + 1 == nn ? 0 : j0 + 1;
  const double* r0 = opd.data() + j0 * nn;
  const double* r1 = opd.data() + j1 * nn;
  return (1.0 - wv) * ((1.0 - wu) * r0[i0] + wu * r0[i1]) +
         wv * ((1.0 - wu) * r1[i0] + wu * r1[i1]);
}

PhaseScreen make_von_karman_screen(int n, double dx, double r0_500nm, double outer_scale,
                                   double fraction, std::uint64_t seed, bool subharmonics,
                                   int period) {
  if (n < 2 || !(dx > 0.0) || !(r0_500nm > 0.0) || !(outer_scale > 0.0) || !(fraction >= 0.0))
    throw std::invalid_argument("make_von_karman_screen: bad size, spacing or turbulence");
  if (period == 0) period = n;
  if (period < 2 || period > n)
    throw std::invalid_argument("make_von_karman_screen: period " + std::to_string(period) +
                                ": expected 2 to n = " + std::to_string(n));
  const int full = n;
  n = period;  // the FFT part's side; tiled onto the full x full screen below
  const std::size_t nn = std::size_t(n) * n;
  const double length = n * dx;
  const double df = 1.0 / length;
  NormalGenerator normal(seed);

  // FFT part: c_k = (a + i b) sqrt(Phi(f_k)) df, c_0 = 0.
  auto* c = static_cast<fftw_complex*>(fftw_malloc(sizeof(fftw_complex) * nn));
  if (c == nullptr) throw std::bad_alloc();
  const auto signed_index = [n](int i) { return 2 * i < n ? i : i - n; };  // [-n/2, n/2)
  for (int j = 0; j < n; ++j) {
    const double fy = signed_index(j) * df;
    for (int i = 0; i < n; ++i) {
      const double fx = signed_index(i) * df;
      const double amp =
          (i == 0 && j == 0)
              ? 0.0
              : std::sqrt(von_karman_psd(std::hypot(fx, fy), r0_500nm, outer_scale, fraction)) * df;
      const double a = normal();
      const double b = normal();
      c[std::size_t(j) * n + i][0] = amp * a;
      c[std::size_t(j) * n + i][1] = amp * b;
    }
  }
  // Row-major with the last index (x) fastest: FFTW's n0 = ny, n1 = nx. Planned like the
  // engine's transforms (under its planner lock, with no wisdom: the same screen whatever
  // wisdom the process holds).
  fftw_plan plan = nullptr;
  {
    const FftwPlanningSession<double> session({});
    plan = fftw_plan_dft_2d(n, n, c, c, FFTW_BACKWARD, session.flags());
  }
  if (plan == nullptr) {
    fftw_free(c);
    throw std::runtime_error("make_von_karman_screen: FFTW planning failed");
  }
  fftw_execute(plan);
  {
    const auto lock = lock_fftw_planner();
    fftw_destroy_plan(plan);
  }

  PhaseScreen s;
  s.n = full;
  s.dx = dx;
  s.opd.resize(std::size_t(full) * full);
  for (int j = 0; j < full; ++j)
    for (int i = 0; i < full; ++i)
      s.opd[std::size_t(j) * full + i] = c[std::size_t(j % n) * n + i % n][0];
  fftw_free(c);

  if (!subharmonics) return s;

  // Subharmonics, evaluated separably: for each level p and column index m,
  //   e_pm(y) = sum_n c_pmn exp(2 pi i df_p n y),
  //   opd_sh(x, y) = Re sum_pm e_pm(y) exp(2 pi i df_p m x).
  constexpr int kLevels = 3;
  using cplx = std::complex<double>;
  std::vector<cplx> coef(kLevels * 9);
  // ex[(p 3 + q) n + i] = exp(2 pi i df_p (q - 1) i dx), used along x and along y.
  n = full;  // the subharmonics of the period's missing cell, evaluated on the full screen
  std::vector<cplx> ex(std::size_t(kLevels) * 3 * n);
  double dfp = df;
  for (int p = 0; p < kLevels; ++p) {
    dfp /= 3.0;
    for (int q = 0; q < 3; ++q) {
      const double m = q - 1;
      for (int i = 0; i < n; ++i) {
        const double ph = 2.0 * kPi * dfp * m * (i * dx);
        ex[(std::size_t(p) * 3 + q) * n + i] = cplx(std::cos(ph), std::sin(ph));
      }
    }
    for (int b = 0; b < 3; ++b) {
      for (int a = 0; a < 3; ++a) {
        cplx& cc = coef[std::size_t(p) * 9 + b * 3 + a];
        if (a == 1 && b == 1) {
          cc = 0.0;
          continue;
        }
        const double f = dfp * std::hypot(a - 1.0, b - 1.0);
        const double amp = std::sqrt(von_karman_psd(f, r0_500nm, outer_scale, fraction)) * dfp;
        const double re = normal();
        const double im = normal();
        cc = cplx(amp * re, amp * im);
      }
    }
  }
  const std::size_t n_full = std::size_t(n) * n;
  std::vector<double> low(n_full);
  std::vector<cplx> e(std::size_t(kLevels) * 3);
  double mean = 0.0;
  for (int j = 0; j < n; ++j) {
    for (int p = 0; p < kLevels; ++p)
      for (int a = 0; a < 3; ++a) {
        cplx sum = 0.0;
        for (int b = 0; b < 3; ++b)
          sum += coef[std::size_t(p) * 9 + b * 3 + a] * ex[(std::size_t(p) * 3 + b) * n + j];
        e[std::size_t(p) * 3 + a] = sum;
      }
    double row = 0.0;
    for (int i = 0; i < n; ++i) {
      double v = 0.0;
      for (int pa = 0; pa < kLevels * 3; ++pa) {
        const cplx& w = ex[std::size_t(pa) * n + i];
        v += e[pa].real() * w.real() - e[pa].imag() * w.imag();
      }
      low[std::size_t(j) * n + i] = v;
      row += v;
    }
    mean += row;
  }
  mean /= static_cast<double>(n_full);
  for (std::size_t k = 0; k < n_full; ++k) s.opd[k] += low[k] - mean;
  return s;
}

}  // namespace tomo::sim
