#include "preconditioners/fftw_plan.hpp"

#include <fftw3.h>

#include <mutex>
#include <stdexcept>

namespace tomo {

namespace {
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}
void init_threads_once() {
  static const bool done = [] {
    fftw_init_threads();
    fftwf_init_threads();
    return true;
  }();
  (void)done;
}
}  // namespace

std::unique_lock<std::mutex> lock_fftw_planner() {
  std::unique_lock<std::mutex> lock(planner_mutex());
  init_threads_once();
  return lock;
}

template <class T>
FftwPlan2d<T>::FftwPlan2d(int nx, int ny, int howmany, T* real, std::complex<T>* spectrum,
                          int threads, bool measure) {
  const auto lock = lock_fftw_planner();
  Traits::threads(threads);
  const int n[2] = {ny, nx};
  const int real_dist = nx * ny;
  const int spec_dist = (nx / 2 + 1) * ny;
  auto* c = reinterpret_cast<typename Traits::Complex*>(spectrum);
  // FFTW_MEASURE overwrites the arrays while planning: callers plan before filling them.
  const unsigned flags = (measure ? FFTW_MEASURE : FFTW_ESTIMATE);
  forward_ = Traits::many_r2c(2, n, howmany, real, nullptr, 1, real_dist, c, nullptr, 1, spec_dist,
                              flags);
  inverse_ = Traits::many_c2r(2, n, howmany, c, nullptr, 1, spec_dist, real, nullptr, 1, real_dist,
                              flags | FFTW_DESTROY_INPUT);
  if (forward_ == nullptr || inverse_ == nullptr) throw std::runtime_error("FFTW planning failed");
}

template <class T>
FftwPlan2d<T>::~FftwPlan2d() {
  const auto lock = lock_fftw_planner();
  if (forward_ != nullptr) Traits::destroy(forward_);
  if (inverse_ != nullptr) Traits::destroy(inverse_);
}

template class FftwPlan2d<float>;
template class FftwPlan2d<double>;

}  // namespace tomo
