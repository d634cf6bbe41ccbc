// A thin RAII layer over FFTW for float and double: aligned buffers and batched 2-D real
// transforms planned once on those buffers.
//
// Planning is done once, from one thread, at construction (FFTW's planner is not thread-safe;
// execution is). FFTW_ESTIMATE is the default: its plans do not depend on timing, so two
// instances built from the same geometry give bit-identical results. FFTW_MEASURE may be
// asked for when speed matters more than run-to-run reproducibility.
#pragma once

#include <fftw3.h>

#include <complex>
#include <cstddef>
#include <mutex>

namespace tomo {

template <class T>
struct FftwTraits;

template <>
struct FftwTraits<double> {
  using Complex = fftw_complex;
  using Plan = fftw_plan;
  static void* malloc(std::size_t bytes) { return fftw_malloc(bytes); }
  static void free(void* p) { fftw_free(p); }
  static void destroy(Plan p) { fftw_destroy_plan(p); }
  static void execute(Plan p) { fftw_execute(p); }
  static void threads(int n) { fftw_plan_with_nthreads(n); }
  static Plan many_r2c(int rank, const int* n, int howmany, double* in, const int* inembed,
                       int istride, int idist, Complex* out, const int* onembed, int ostride,
                       int odist, unsigned flags) {
    return fftw_plan_many_dft_r2c(rank, n, howmany, in, inembed, istride, idist, out, onembed,
                                  ostride, odist, flags);
  }
  static Plan many_c2r(int rank, const int* n, int howmany, Complex* in, const int* inembed,
                       int istride, int idist, double* out, const int* onembed, int ostride,
                       int odist, unsigned flags) {
    return fftw_plan_many_dft_c2r(rank, n, howmany, in, inembed, istride, idist, out, onembed,
                                  ostride, odist, flags);
  }
  static Plan many_dft(int rank, const int* n, int howmany, Complex* in, const int* inembed,
                       int istride, int idist, Complex* out, const int* onembed, int ostride,
                       int odist, int sign, unsigned flags) {
    return fftw_plan_many_dft(rank, n, howmany, in, inembed, istride, idist, out, onembed,
                              ostride, odist, sign, flags);
  }
  // New-array execution (thread-safe; the arrays must match the plan's alignment).
  static void execute_r2c(Plan p, double* in, Complex* out) { fftw_execute_dft_r2c(p, in, out); }
  static void execute_c2r(Plan p, Complex* in, double* out) { fftw_execute_dft_c2r(p, in, out); }
  static void execute_dft(Plan p, Complex* in, Complex* out) { fftw_execute_dft(p, in, out); }
  static int alignment_of(double* p) { return fftw_alignment_of(p); }
};

template <>
struct FftwTraits<float> {
  using Complex = fftwf_complex;
  using Plan = fftwf_plan;
  static void* malloc(std::size_t bytes) { return fftwf_malloc(bytes); }
  static void free(void* p) { fftwf_free(p); }
  static void destroy(Plan p) { fftwf_destroy_plan(p); }
  static void execute(Plan p) { fftwf_execute(p); }
  static void threads(int n) { fftwf_plan_with_nthreads(n); }
  static Plan many_r2c(int rank, const int* n, int howmany, float* in, const int* inembed,
                       int istride, int idist, Complex* out, const int* onembed, int ostride,
                       int odist, unsigned flags) {
    return fftwf_plan_many_dft_r2c(rank, n, howmany, in, inembed, istride, idist, out, onembed,
                                   ostride, odist, flags);
  }
  static Plan many_c2r(int rank, const int* n, int howmany, Complex* in, const int* inembed,
                       int istride, int idist, float* out, const int* onembed, int ostride,
                       int odist, unsigned flags) {
    return fftwf_plan_many_dft_c2r(rank, n, howmany, in, inembed, istride, idist, out, onembed,
                                   ostride, odist, flags);
  }
  static Plan many_dft(int rank, const int* n, int howmany, Complex* in, const int* inembed,
                       int istride, int idist, Complex* out, const int* onembed, int ostride,
                       int odist, int sign, unsigned flags) {
    return fftwf_plan_many_dft(rank, n, howmany, in, inembed, istride, idist, out, onembed,
                              ostride, odist, sign, flags);
  }
  // New-array execution (thread-safe; the arrays must match the plan's alignment).
  static void execute_r2c(Plan p, float* in, Complex* out) { fftwf_execute_dft_r2c(p, in, out); }
  static void execute_c2r(Plan p, Complex* in, float* out) { fftwf_execute_dft_c2r(p, in, out); }
  static void execute_dft(Plan p, Complex* in, Complex* out) { fftwf_execute_dft(p, in, out); }
  static int alignment_of(float* p) { return fftwf_alignment_of(p); }
};

// FFTW's planner is not thread-safe: every plan is made and destroyed under this lock, which
// also initialises FFTW's threads once.
std::unique_lock<std::mutex> lock_fftw_planner();

// An aligned buffer from fftw_malloc, zero-initialised.
template <class V>
class FftwBuffer {
 public:
  FftwBuffer() = default;
  explicit FftwBuffer(std::size_t n) : n_(n) {
    data_ = static_cast<V*>(fftw_malloc(n * sizeof(V)));
    for (std::size_t i = 0; i < n; ++i) data_[i] = V{};
  }
  FftwBuffer(const FftwBuffer&) = delete;
  FftwBuffer& operator=(const FftwBuffer&) = delete;
  FftwBuffer(FftwBuffer&& o) noexcept : data_(o.data_), n_(o.n_) { o.data_ = nullptr; }
  FftwBuffer& operator=(FftwBuffer&& o) noexcept {
    std::swap(data_, o.data_);
    std::swap(n_, o.n_);
    return *this;
  }
  ~FftwBuffer() { fftw_free(data_); }
  [[nodiscard]] V* data() const { return data_; }
  [[nodiscard]] std::size_t size() const { return n_; }

 private:
  V* data_ = nullptr;
  std::size_t n_ = 0;
};

// A batch of `howmany` real 2-D transforms of ny x nx (x fastest), forward (r2c) and
// inverse (c2r, unnormalised), planned on caller-owned buffers.
template <class T>
class FftwPlan2d {
 public:
  using Traits = FftwTraits<T>;
  FftwPlan2d(int nx, int ny, int howmany, T* real, std::complex<T>* spectrum, int threads,
             bool measure);
  FftwPlan2d(const FftwPlan2d&) = delete;
  FftwPlan2d& operator=(const FftwPlan2d&) = delete;
  ~FftwPlan2d();
  void forward() const noexcept { Traits::execute(forward_); }
  void inverse() const noexcept { Traits::execute(inverse_); }

 private:
  typename Traits::Plan forward_ = nullptr, inverse_ = nullptr;
};

}  // namespace tomo
