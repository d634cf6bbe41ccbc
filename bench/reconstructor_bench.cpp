// Real-time path benchmarks: one frame of the reconstructor and its stages, on the ELT cases.
//
//   BM_Frame/<case>/<precision>/threads:T   reconstruct() with 2 FDPCG iterations (warm start)
//   BM_Frame1<float>                        the same with 1 iteration
//   BM_Rhs, BM_A, BM_FD, BM_Projection     the stages: b = M^T C^-1 s, one A x, one M^-1 r,
//                                          the science projection (trace_all)
//   BM_TwoLevel                             M^-1 r of fd-coarse (coarse spacing 4; its set-up
//                                          time and coarse sizes as counters)
//   BM_Update                               rebuilding operators and preconditioner (wind update)
//   BM_Triad, BM_Fft                        the machine's memory and FFT throughput (roofline)
//   BM_PaddedFft                            the preconditioner's pruned transforms alone
//   BM_PaddedFft_rows, BM_FD_rows, ..._columns  the same and M^-1 with the spectra stored by
//                                           rows or by columns (SpectrumLayout)
//   BM_FftRows, BM_FftColumns               its two passes' FFTW plans alone (measured plans):
//                                          the real rows (r2c + c2r), the complex columns
//   BM_Frame_measure, BM_FD_measure         the same with FFTW_MEASURE plans
//   BM_Frame_fd_in_float<double>, BM_FD_in_float<double>  a double frame with its FD
//                                          preconditioner in float, and that M^-1 alone
//
// Cases: narrow/wide x single/multi1 (one previous step, 50 ms)/multi4 (4 steps up to 50 ms),
// and ring300 (0.25 m grid, single step). Repetitions with the max statistic give jitter.
#include <benchmark/benchmark.h>

#include <fftw3.h>
#include "bench/main.hpp"

#include <chrono>
#include <map>
#include <memory>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"
#include "fft/padded_fft.hpp"
#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"

namespace tomo {
namespace {

struct Case {
  std::string name, preset;
  std::vector<std::string> overrides;
};

const std::vector<Case>& cases() {
  static const std::vector<Case> c = {
      {"narrow_single", "elt_8lgs_narrow", {"time_offsets.dt_s=[]"}},
      {"narrow_multi1", "elt_8lgs_narrow", {"time_offsets.dt_s=[0.05]"}},
      {"narrow_multi4", "elt_8lgs_narrow", {"time_offsets={count: 4, dt_max_s: 0.05}"}},
      {"wide_single", "elt_8lgs_wide", {"time_offsets.dt_s=[]"}},
      {"wide_multi1", "elt_8lgs_wide", {"time_offsets.dt_s=[0.05]"}},
      {"wide_multi4", "elt_8lgs_wide", {"time_offsets={count: 4, dt_max_s: 0.05}"}},
      {"ring300_single", "elt_8lgs_ring300", {}},
      {"ring300_multi1", "elt_8lgs_ring300", {"time_offsets.dt_s=[0.05]"}},
  };
  return c;
}

const SystemGeometry& geometry(const Case& c) {
  static std::map<std::string, SystemGeometry> cache;
  auto it = cache.find(c.name);
  if (it == cache.end()) it = cache.emplace(c.name, load_config(c.preset, c.overrides)).first;
  return it->second;
}

template <class T>
Vec<T> smooth_slopes(const SystemGeometry& g) {
  Vec<T> s(g.n_slopes());
  for (Index i = 0; i < s.size(); ++i) s[i] = static_cast<T>(1e-7 * std::sin(0.001 * double(i)));
  return s;
}

template <class T>
void bm_frame(benchmark::State& state, const Case& c, int threads, bool measure = false,
              bool fd_in_float = false, int iterations = 2) {
  const SystemGeometry& g = geometry(c);
  ReconstructorOptions o;
  o.threads = threads;
  o.fourier.planning.measure = measure;
  o.fourier_in_float = fd_in_float;
  o.iterations = iterations;
  Reconstructor<T> rec(g, o);
  const Vec<T> s = smooth_slopes<T>(g);
  for (int k = 0; k < 5; ++k) rec.reconstruct(s);
  for (auto _ : state) {
    benchmark::DoNotOptimize(rec.reconstruct(s));
  }
  state.counters["unknowns"] = double(g.n_unknowns());
}

template <class T>
void bm_stage(benchmark::State& state, const Case& c, int threads, int stage, bool measure = false,
              SpectrumLayout layout = SpectrumLayout::automatic) {
  const SystemGeometry& g = geometry(c);
  const NormalOperator<T> a(g, threads);
  const FourierPreconditioner<T> fd(
      g, {.threads = threads, .planning = {.measure = measure}, .layout = layout});
  std::vector<RayTrace<T>> rays;
  for (const Direction& d : g.science())
    rays.emplace_back(g, g.wfs()[0].nodes(g.oversampling()), GuideStar{d}, 0.0);
  Vec<T> x = Vec<T>::Random(a.cols()), y(a.cols());
  Vec<T> s = Vec<T>::Random(a.model().rows());
  std::vector<Vec<T>> p(rays.size(), Vec<T>(rays[0].rows()));
  for (auto _ : state) {
    switch (stage) {
      case 0: a.rhs(s, y); break;
      case 1: a.apply(x, y); break;
      case 2: fd.apply(x, y); break;
      case 3: trace_all(rays, x, p, threads); break;
    }
    benchmark::ClobberMemory();
  }
  state.counters["unknowns"] = double(g.n_unknowns());
  if (stage == 2) {
    state.counters["fft_nx"] = fd.fft_nx();
    state.counters["fft_ny"] = fd.fft_ny();
    state.counters["memory_MiB"] = double(fd.memory_bytes()) / (1 << 20);
  }
}

// M^-1 r of the two-level preconditioner (two_level.hpp), coarse spacing 4; its set-up time and
// the sizes of its coarse system as counters.
template <class T>
void bm_two_level(benchmark::State& state, const Case& c, int threads) {
  const SystemGeometry& g = geometry(c);
  const NormalOperator<T> a(g, threads);
  const auto t0 = std::chrono::steady_clock::now();
  const TwoLevelPreconditioner<T> m(g, a, 4, {.threads = threads});
  const double setup_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  Vec<T> x = Vec<T>::Random(a.cols()), y(a.cols());
  for (auto _ : state) {
    m.apply(x, y);
    benchmark::ClobberMemory();
  }
  state.counters["setup_s"] = setup_s;
  state.counters["coarse_nodes"] = double(m.coarse_size());
  state.counters["coarse_nonzeros"] = double(m.coarse_nonzeros());
  state.counters["factor_nonzeros"] = double(m.factor_nonzeros());
  state.counters["supernodes"] = double(m.factor().supernodes());
  state.counters["stored_values"] = double(m.factor().stored_values());
  state.counters["max_width"] = double(m.factor().max_width());
  state.counters["parallel_values"] = double(m.factor().parallel_values());
  state.counters["group_values"] = double(m.factor().group_values(0) + m.factor().group_values(1));
}

// M^-1 r for a double solver, in float (FourierPreconditionerInFloat).
void bm_fd_in_float(benchmark::State& state, const Case& c, int threads) {
  const SystemGeometry& g = geometry(c);
  const FourierPreconditionerInFloat fd(g, {.threads = threads});
  Vec<double> x = Vec<double>::Random(fd.cols()), y(fd.cols());
  for (auto _ : state) {
    fd.apply(x, y);
    benchmark::ClobberMemory();
  }
  state.counters["memory_MiB"] = double(fd.memory_bytes()) / (1 << 20);
}

void bm_update(benchmark::State& state, const Case& c, int threads) {
  const SystemGeometry& g = geometry(c);
  ReconstructorOptions o;
  o.threads = threads;
  Reconstructor<double> rec(g, o);
  std::vector<double> vx, vy;
  for (const Layer& l : g.layers()) {
    vx.push_back(l.wind_x_ms * 0.9);
    vy.push_back(l.wind_y_ms * 0.9);
  }
  for (auto _ : state) rec.update_wind(vx, vy);
}

// Memory throughput: a = b + s c over 3 arrays of 8M doubles (192 MB moved per pass).
void bm_triad(benchmark::State& state, int threads) {
  const Index n = Index(1) << 23;
  Vec<double> a(n), b = Vec<double>::Random(n), c = Vec<double>::Random(n);
  for (auto _ : state) {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (Index i = 0; i < n; ++i) a[i] = b[i] + 1.5 * c[i];
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * n * 3 * 8);
}

// FFT throughput: a batch of 7 real 2-D transforms, forward and inverse, of the FD size.
template <class T>
void bm_fft(benchmark::State& state, const Case& c, int threads) {
  const SystemGeometry& g = geometry(c);
  const FourierPreconditioner<T> probe(g, {.threads = threads});
  const int nx = probe.fft_nx(), ny = probe.fft_ny(), L = g.n_layers();
  FftwBuffer<T> real(std::size_t(L) * nx * ny);
  FftwBuffer<std::complex<T>> spec(std::size_t(L) * (nx / 2 + 1) * ny);
  FftwPlan2d<T> plan(nx, ny, L, real.data(), spec.data(), threads);
  for (auto _ : state) {
    plan.forward();
    plan.inverse();
  }
  // 2 transforms of 2.5 N log2 N flops each (the usual real-FFT count).
  const double n = double(nx) * ny;
  state.counters["flops"] = benchmark::Counter(
      2.0 * L * 2.5 * n * std::log2(n) * double(state.iterations()), benchmark::Counter::kIsRate);
}

// The transforms the preconditioner runs: every layer zero-padded into the same grid, the
// padding rows pruned (PaddedFft), forward and inverse.
template <class T>
void bm_padded_fft(benchmark::State& state, const Case& c, int threads,
                   SpectrumLayout layout = SpectrumLayout::automatic) {
  const SystemGeometry& g = geometry(c);
  const FourierPreconditioner<T> probe(g, {.threads = threads});
  std::vector<typename PaddedFft<T>::Size> sizes;
  for (const Grid& grid : g.grids()) sizes.push_back({grid.nx, grid.ny});
  const PaddedFft<T> fft(probe.fft_nx(), probe.fft_ny(), sizes, threads, {}, layout);
  const Vec<T> in = Vec<T>::Random(g.n_unknowns());
  Vec<T> out(g.n_unknowns());
  for (auto _ : state) {
    fft.forward(in.data());
    fft.inverse(out.data(), T(1));
    benchmark::ClobberMemory();
  }
}

// One pass of the preconditioner's transforms on the whole FD grid, with the shapes PaddedFft
// plans for spectra stored by columns (8 transforms per plan; measured plans): the real row
// transforms, r2c and c2r, of every row, their frequencies ny apart (rows = true), or the
// complex column transforms, forward and backward, of every column of the half spectrum,
// contiguous. (Before commit d24bc7c: the row-major shapes, contiguous rows and strided
// columns.)
template <class T>
void bm_fft_pass(benchmark::State& state, const Case& c, bool rows) {
  using Traits = FftwTraits<T>;
  using C = typename Traits::Complex;
  const auto [nx, ny] = fourier_grid(geometry(c));
  const int nxc = nx / 2 + 1, chunk = 8;
  FftwBuffer<T> real(std::size_t(chunk) * nx);
  FftwBuffer<std::complex<T>> a(std::size_t(nxc) * ny), b(std::size_t(nxc) * ny);
  auto* ca = reinterpret_cast<C*>(a.data());
  auto* cb = reinterpret_cast<C*>(b.data());
  const int n_row[1] = {nx}, n_column[1] = {ny};
  typename Traits::Plan forward = nullptr, inverse = nullptr;
  {
    FftwPlanningSession<T> session({.measure = true});
    const unsigned f = session.flags();
    if (rows) {
      // The spectra are stored column by column: each row's frequencies ny apart.
      forward =
          Traits::many_r2c(1, n_row, chunk, real.data(), nullptr, 1, nx, ca, nullptr, ny, 1, f);
      inverse = Traits::many_c2r(1, n_row, chunk, cb, nullptr, ny, 1, real.data(), nullptr, 1, nx,
                                 f | FFTW_DESTROY_INPUT);
    } else {
      // and contiguous columns.
      forward = Traits::many_dft(1, n_column, chunk, ca, nullptr, 1, ny, cb, nullptr, 1, ny,
                                 FFTW_FORWARD, f | FFTW_PRESERVE_INPUT);
      inverse = Traits::many_dft(1, n_column, chunk, cb, nullptr, 1, ny, cb, nullptr, 1, ny,
                                 FFTW_BACKWARD, f);
    }
    session.commit();
  }
  for (auto _ : state) {
    if (rows) {
      for (int j = 0; j + chunk <= ny; j += chunk) {
        Traits::execute_r2c(forward, real.data(), ca + j);
        Traits::execute_c2r(inverse, cb + j, real.data());
      }
    } else {
      for (int p = 0; p + chunk <= nxc; p += chunk) {
        Traits::execute_dft(forward, ca + Index(p) * ny, cb + Index(p) * ny);
        Traits::execute_dft(inverse, cb + Index(p) * ny, cb + Index(p) * ny);
      }
    }
    benchmark::ClobberMemory();
  }
  const auto lock = lock_fftw_planner();
  Traits::destroy(forward);
  Traits::destroy(inverse);
}

void register_all() {
  for (int threads : {1, 2}) {
    const std::string t = "/threads:" + std::to_string(threads);
    for (const Case& c : cases()) {
      auto reg = [&](const std::string& name, auto fn) {
        return benchmark::RegisterBenchmark((name + "/" + c.name + t).c_str(), fn)
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
      };
      reg("BM_Frame<float>", [=](benchmark::State& s) { bm_frame<float>(s, c, threads); });
      reg("BM_Frame<double>", [=](benchmark::State& s) { bm_frame<double>(s, c, threads); });
      reg("BM_Frame1<float>",
          [=](benchmark::State& s) { bm_frame<float>(s, c, threads, false, false, 1); });
      reg("BM_Rhs<float>", [=](benchmark::State& s) { bm_stage<float>(s, c, threads, 0); });
      reg("BM_A<float>", [=](benchmark::State& s) { bm_stage<float>(s, c, threads, 1); });
      reg("BM_FD<float>", [=](benchmark::State& s) { bm_stage<float>(s, c, threads, 2); });
      reg("BM_Projection<float>", [=](benchmark::State& s) { bm_stage<float>(s, c, threads, 3); });
      reg("BM_A<double>", [=](benchmark::State& s) { bm_stage<double>(s, c, threads, 1); });
      reg("BM_FD<double>", [=](benchmark::State& s) { bm_stage<double>(s, c, threads, 2); });
      reg("BM_FD_in_float<double>", [=](benchmark::State& s) { bm_fd_in_float(s, c, threads); });
      reg("BM_TwoLevel<float>", [=](benchmark::State& s) { bm_two_level<float>(s, c, threads); });
      reg("BM_TwoLevel<double>", [=](benchmark::State& s) { bm_two_level<double>(s, c, threads); });
      reg("BM_Frame_fd_in_float<double>",
          [=](benchmark::State& s) { bm_frame<double>(s, c, threads, false, true); });
      reg("BM_Fft<double>", [=](benchmark::State& s) { bm_fft<double>(s, c, threads); });
      reg("BM_Fft<float>", [=](benchmark::State& s) { bm_fft<float>(s, c, threads); });
      reg("BM_PaddedFft<double>",
          [=](benchmark::State& s) { bm_padded_fft<double>(s, c, threads); });
      reg("BM_PaddedFft<float>", [=](benchmark::State& s) { bm_padded_fft<float>(s, c, threads); });
      for (const auto& [name, layout] :
           {std::pair{"_rows", SpectrumLayout::rows}, {"_columns", SpectrumLayout::columns}}) {
        const std::string n = name;
        reg("BM_PaddedFft" + n + "<float>",
            [=](benchmark::State& s) { bm_padded_fft<float>(s, c, threads, layout); });
        reg("BM_PaddedFft" + n + "<double>",
            [=](benchmark::State& s) { bm_padded_fft<double>(s, c, threads, layout); });
        reg("BM_FD" + n + "<float>",
            [=](benchmark::State& s) { bm_stage<float>(s, c, threads, 2, false, layout); });
        reg("BM_FD" + n + "<double>",
            [=](benchmark::State& s) { bm_stage<double>(s, c, threads, 2, false, layout); });
      }
      // FFTW_MEASURE plans for the preconditioner's transforms (reproducible within a process).
      reg("BM_Frame_measure<float>",
          [=](benchmark::State& s) { bm_frame<float>(s, c, threads, true); });
      reg("BM_Frame_measure<double>",
          [=](benchmark::State& s) { bm_frame<double>(s, c, threads, true); });
      reg("BM_FD_measure<float>",
          [=](benchmark::State& s) { bm_stage<float>(s, c, threads, 2, true); });
      reg("BM_FD_measure<double>",
          [=](benchmark::State& s) { bm_stage<double>(s, c, threads, 2, true); });
      if (c.name.rfind("ring300", 0) == 0)
        reg("BM_Update", [=](benchmark::State& s) { bm_update(s, c, threads); })->Iterations(3);
      if (threads == 1) {  // single-threaded plans, as PaddedFft's
        reg("BM_FftRows<float>", [=](benchmark::State& s) { bm_fft_pass<float>(s, c, true); });
        reg("BM_FftRows<double>", [=](benchmark::State& s) { bm_fft_pass<double>(s, c, true); });
        reg("BM_FftColumns<float>", [=](benchmark::State& s) { bm_fft_pass<float>(s, c, false); });
        reg("BM_FftColumns<double>",
            [=](benchmark::State& s) { bm_fft_pass<double>(s, c, false); });
      }
    }
    benchmark::RegisterBenchmark(("BM_Triad" + t).c_str(),
                                 [=](benchmark::State& s) { bm_triad(s, threads); })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
}

}  // namespace
}  // namespace tomo

int main(int argc, char** argv) { return tomo::bench::run(argc, argv, tomo::register_all); }
