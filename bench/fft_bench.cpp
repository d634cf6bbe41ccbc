// FFTW's speed per transform size, the table behind fft_fast_size (fft/fft_size.hpp):
// every even 2-3-5-7-smooth size n from 32 to 1024, 8 one-dimensional transforms per plan
// (the chunks PaddedFft runs), single-threaded, under FFTW_ESTIMATE and FFTW_MEASURE plans.
//
//   BM_FftSize<T>/columns/<planning>/n   complex, contiguous, out of place, forward then
//                                        backward in place: the column pass
//   BM_FftSize<T>/rows/<planning>/n      real to complex and back, the complex values n apart
//                                        (the row pass with the spectra stored by columns)
//
// Counter ns_per_point: the time of one transform pair over 8 n. A size whose estimated plans
// run within about 1.2x of its measured ones, and fast per point, belongs in fft_fast_size's
// list; run this on another machine or FFTW build to check the list there:
//   build/release/bin/fft_bench --benchmark_filter='BM_FftSize<float>' --benchmark_min_time=0.05
#include <benchmark/benchmark.h>

#include <complex>
#include <string>
#include <vector>

#include "bench/main.hpp"
#include "fft/fft_size.hpp"
#include "fft/fftw_plan.hpp"

namespace tomo {
namespace {

constexpr int kChunk = 8;

template <class T>
void bm_fft_size(benchmark::State& state, int n, bool rows, bool measure) {
  using Traits = FftwTraits<T>;
  using C = typename Traits::Complex;
  const int nc = n / 2 + 1;  // a real row's frequencies
  // rows: kChunk real rows of n, row j's frequency p at p n + j; columns: kChunk contiguous
  // complex columns of n. Each pair starts from the same input (nothing grows).
  FftwBuffer<T> real(std::size_t(kChunk) * n), real_out(real.size());
  FftwBuffer<std::complex<T>> a(std::size_t(rows ? nc : kChunk) * n);
  FftwBuffer<std::complex<T>> b(rows ? 0 : a.size());
  auto* ca = reinterpret_cast<C*>(a.data());
  auto* cb = reinterpret_cast<C*>(b.data());
  const int size[1] = {n};
  typename Traits::Plan forward = nullptr, backward = nullptr;
  {
    FftwPlanningSession<T> session({.measure = measure});
    const unsigned f = session.flags();
    Traits::threads(1);
    if (rows) {
      forward = Traits::many_r2c(1, size, kChunk, real.data(), nullptr, 1, n, ca, nullptr, n, 1, f);
      backward = Traits::many_c2r(1, size, kChunk, ca, nullptr, n, 1, real_out.data(), nullptr, 1,
                                  n, f | FFTW_DESTROY_INPUT);
    } else {
      forward = Traits::many_dft(1, size, kChunk, ca, nullptr, 1, n, cb, nullptr, 1, n,
                                 FFTW_FORWARD, f | FFTW_PRESERVE_INPUT);
      backward =
          Traits::many_dft(1, size, kChunk, cb, nullptr, 1, n, cb, nullptr, 1, n, FFTW_BACKWARD, f);
    }
    session.commit();
  }
  if (forward == nullptr || backward == nullptr) {
    state.SkipWithError("FFTW planning failed");
    return;
  }
  for (std::size_t i = 0; i < real.size(); ++i) real.data()[i] = T(i % 7);
  for (std::size_t i = 0; i < a.size(); ++i) a.data()[i] = {T(i % 5), T(i % 3)};
  for (auto _ : state) {
    if (rows) {
      Traits::execute_r2c(forward, real.data(), ca);
      Traits::execute_c2r(backward, ca, real_out.data());  // destroys ca: rewritten next
    } else {
      Traits::execute_dft(forward, ca, cb);
      Traits::execute_dft(backward, cb, cb);
    }
    benchmark::ClobberMemory();
  }
  {
    const auto lock = lock_fftw_planner();
    Traits::destroy(forward);
    Traits::destroy(backward);
  }
  state.counters["ns_per_point"] =
      benchmark::Counter(double(kChunk) * n * double(state.iterations()),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["fast_size"] = fft_fast_size(n) == n ? 1 : 0;
}

template <class T>
void register_sizes(const std::string& type) {
  for (int n = fft_friendly_size(32); n <= 1024; n = fft_friendly_size(n + 2))
    for (const bool rows : {false, true})
      for (const bool measure : {false, true}) {
        const std::string name = "BM_FftSize<" + type + ">/" + (rows ? "rows" : "columns") + "/" +
                                 (measure ? "measure" : "estimate") + "/" + std::to_string(n);
        benchmark::RegisterBenchmark(name.c_str(), [=](benchmark::State& s) {
          bm_fft_size<T>(s, n, rows, measure);
        })->Unit(benchmark::kMicrosecond);
      }
}

}  // namespace
}  // namespace tomo

int main(int argc, char** argv) {
  return tomo::bench::run(argc, argv, [] {
    tomo::register_sizes<float>("float");
    tomo::register_sizes<double>("double");
  });
}
