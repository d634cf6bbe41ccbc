// A thin RAII layer over FFTW for float and double: aligned buffers and batched 2-D real
// transforms planned once on those buffers.
//
// Planning is done once, from one thread, at construction (FFTW's planner is not thread-safe;
// execution is). FFTW_ESTIMATE is the default: its plans do not depend on timing, so two
// instances built from the same geometry give bit-identical results. FFTW_MEASURE may be
// asked for when speed matters more than run-to-run reproducibility, and a wisdom file gives
// both (FftPlanning).
#pragma once

#include <fftw3.h>

#include <complex>
#include <cstddef>
#include <mutex>
#include <string>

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
    return fftw_plan_many_dft(rank, n, howmany, in, inembed, istride, idist, out, onembed, ostride,
                              odist, sign, flags);
  }
  // New-array execution (thread-safe; the arrays must match the plan's alignment).
  static void execute_r2c(Plan p, double* in, Complex* out) { fftw_execute_dft_r2c(p, in, out); }
  static void execute_c2r(Plan p, Complex* in, double* out) { fftw_execute_dft_c2r(p, in, out); }
  static void execute_dft(Plan p, Complex* in, Complex* out) { fftw_execute_dft(p, in, out); }
  static int alignment_of(double* p) { return fftw_alignment_of(p); }
  static constexpr const char* kName = "double";
  static char* export_wisdom() { return fftw_export_wisdom_to_string(); }
  static bool import_wisdom(const char* w) { return fftw_import_wisdom_from_string(w) != 0; }
  static void forget_wisdom() { fftw_forget_wisdom(); }
  static int planner_threads() { return fftw_planner_nthreads(); }
  static const char* version() { return fftw_version; }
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
    return fftwf_plan_many_dft(rank, n, howmany, in, inembed, istride, idist, out, onembed, ostride,
                               odist, sign, flags);
  }
  // New-array execution (thread-safe; the arrays must match the plan's alignment).
  static void execute_r2c(Plan p, float* in, Complex* out) { fftwf_execute_dft_r2c(p, in, out); }
  static void execute_c2r(Plan p, Complex* in, float* out) { fftwf_execute_dft_c2r(p, in, out); }
  static void execute_dft(Plan p, Complex* in, Complex* out) { fftwf_execute_dft(p, in, out); }
  static int alignment_of(float* p) { return fftwf_alignment_of(p); }
  static constexpr const char* kName = "float";
  static char* export_wisdom() { return fftwf_export_wisdom_to_string(); }
  static bool import_wisdom(const char* w) { return fftwf_import_wisdom_from_string(w) != 0; }
  static void forget_wisdom() { fftwf_forget_wisdom(); }
  static int planner_threads() { return fftwf_planner_nthreads(); }
  static const char* version() { return fftwf_version; }
};

// FFTW's planner is not thread-safe: every plan is made and destroyed under this lock, which
// also initialises FFTW's threads once.
std::unique_lock<std::mutex> lock_fftw_planner();

// FFTW wisdom text with its entries (one per line) sorted: FFTW exports them in the order of
// its hash table, which changes when the same wisdom is imported again.
std::string canonical_wisdom(const std::string& text);

// How the engine's transforms are planned.
struct FftPlanning {
  // FFTW_MEASURE: FFTW times candidate plans and keeps the fastest (slower to plan, faster to
  // run). The engine remembers the plans it measured, for the rest of the process, so a
  // second instance of one geometry (or the rebuild after a wind update) gets the same plans
  // without measuring again; another process may measure different ones.
  bool measure = false;
  // An FFTW wisdom file (one precision each): the plans come from it, and those it lacks are
  // measured and added to it (the file is rewritten only then). Every instance, in any
  // process, that plans from the same file gets the same plans, so FFTW_MEASURE speed with
  // FFTW_ESTIMATE's reproducibility. Processes planning from one file at once take turns
  // (an advisory lock on a file of the engine's own in the system's temporary folder, named
  // by the file's path). The path is checked first (a regular file or none yet, in a folder
  // that exists): a refused one creates nothing. Implies measure. Empty: none.
  std::string wisdom_file;
};

// One planning pass under the planner lock, with FFTW's wisdom (its process-wide memory of
// plans) set aside: only the options decide the plans. FFTW uses any wisdom it holds, even
// under FFTW_ESTIMATE, so without this a measured instance, or wisdom loaded by the program
// that embeds the engine, would change the plans, and the last bits, of every later
// estimated instance. The process's own wisdom, and FFTW's planner thread count, are
// restored at the end. This holds against the embedding program's planning only if that
// program does not plan on another thread meanwhile (FFTW's planner is not thread-safe).
//   estimate: no wisdom at all;
//   measure: the plans this process's engine measured before;
//   wisdom file: that file's (std::invalid_argument if it exists but is not FFTW wisdom for
//   T of this FFTW version, std::runtime_error if it cannot be read or locked).
template <class T>
class FftwPlanningSession {
 public:
  explicit FftwPlanningSession(const FftPlanning& planning);
  FftwPlanningSession(const FftwPlanningSession&) = delete;
  FftwPlanningSession& operator=(const FftwPlanningSession&) = delete;
  ~FftwPlanningSession();

  // The planner flags of this pass (FFTW_MEASURE or FFTW_ESTIMATE).
  [[nodiscard]] unsigned flags() const { return flags_; }
  // Keeps what was measured: in the engine's memory, or in the wisdom file (rewritten if it
  // gained plans, with its entries sorted; std::runtime_error if it cannot be written). Call
  // once every plan is made.
  void commit();

 private:
  std::unique_lock<std::mutex> lock_;
  FftPlanning planning_;
  unsigned flags_;
  int file_lock_ = -1;       // descriptor holding the advisory lock on wisdom_file + ".lock"
  std::string file_wisdom_;  // the file's text as read (empty: no file yet)
  char* saved_ = nullptr;    // the process's wisdom before this pass
  int saved_threads_ = 1;    // and its planner thread count
  void restore() noexcept;
};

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
             const FftPlanning& planning = {});
  FftwPlan2d(const FftwPlan2d&) = delete;
  FftwPlan2d& operator=(const FftwPlan2d&) = delete;
  ~FftwPlan2d();
  void forward() const noexcept { Traits::execute(forward_); }
  void inverse() const noexcept { Traits::execute(inverse_); }

 private:
  void destroy_plans() noexcept;  // under the planner lock
  typename Traits::Plan forward_ = nullptr, inverse_ = nullptr;
};

}  // namespace tomo
