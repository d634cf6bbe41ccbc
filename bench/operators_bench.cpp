// Operator benchmarks on elt_8lgs_wide: H, H^T, G, G^T, L^T L and the normal operator A,
// single and multi time-step (one previous step, dt = 50 ms), float and double, 1 and 2
// threads. Only the application is timed; building happens outside the loop.
//
// Counters: bytes and flops per application, counted from the geometry (a lower bound on
// memory traffic: every value read or written once):
//   H    per node and layer: 4 grid values read, 8 flops (bilinear: 6 mul + ... ) + 1 write per node
//   G    per valid subaperture: 4 (os+1) node values read, 2 slopes written, ~4 (os+1) flops
//   LtL  per unknown: two 5-point stencils, ~12 flops, 3 values moved
#include <benchmark/benchmark.h>

#include "bench/main.hpp"

#include <map>
#include <memory>

#include "core/config.hpp"
#include "operators/normal_operator.hpp"

namespace tomo {
namespace {

const SystemGeometry& geometry(bool multi) {
  static std::map<bool, SystemGeometry> cache;
  auto it = cache.find(multi);
  if (it == cache.end()) {
    it = cache
             .emplace(multi, load_config("elt_8lgs_wide", {multi ? "time_offsets.dt_s=[0.05]"
                                                                 : "time_offsets.dt_s=[]"}))
             .first;
  }
  return it->second;
}

struct Sizes {
  double nodes = 0, valid = 0;
};
Sizes sizes(const SystemGeometry& g) {
  Sizes s;
  for (int k = 0; k < g.n_offsets(); ++k)
    for (const Wfs& w : g.wfs()) {
      s.nodes += double(w.nodes(g.oversampling()).size());
      s.valid += w.n_valid();
    }
  return s;
}

void set_counters(benchmark::State& state, double bytes, double flops) {
  state.SetBytesProcessed(static_cast<int64_t>(bytes * double(state.iterations())));
  state.counters["flops"] =
      benchmark::Counter(flops * double(state.iterations()), benchmark::Counter::kIsRate);
}

template <class T>
struct Fixture {
  explicit Fixture(bool multi, int threads)
      : g(geometry(multi)), a(g, threads), x(Vec<T>::Random(g.n_unknowns())), y(x.size()) {
    for (int b = 0; b < a.model().n_beams(); ++b) {
      nodes.emplace_back(Vec<T>::Random(a.model().ray(b).rows()));
      slopes.emplace_back(Vec<T>::Random(a.model().gradient(b % g.n_wfs()).rows()));
    }
  }
  const SystemGeometry& g;
  NormalOperator<T> a;
  Vec<T> x, y;
  std::vector<Vec<T>> nodes, slopes;
};

template <class T>
void bm_ray_trace(benchmark::State& state, bool multi, int threads) {
  Fixture<T> f(multi, threads);
  const int nb = f.a.model().n_beams();
  for (auto _ : state) {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (int b = 0; b < nb; ++b) f.a.model().ray(b).apply(f.x, f.nodes[b]);
    benchmark::ClobberMemory();
  }
  const Sizes s = sizes(f.g);
  set_counters(state, s.nodes * f.g.n_layers() * 5 * sizeof(T), s.nodes * f.g.n_layers() * 8);
}

template <class T>
void bm_ray_trace_adjoint(benchmark::State& state, bool multi, int threads) {
  Fixture<T> f(multi, threads);
  const int nl = f.g.n_layers();
  for (auto _ : state) {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (int l = 0; l < nl; ++l) {
      f.y.segment(f.g.layer_offset(l), f.g.grids()[l].size()).setZero();
      for (int b = 0; b < f.a.model().n_beams(); ++b)
        f.a.model().ray(b).add_layer_adjoint(l, f.nodes[b].data(),
                                             f.y.data() + f.g.layer_offset(l));
    }
    benchmark::ClobberMemory();
  }
  const Sizes s = sizes(f.g);
  set_counters(state, s.nodes * nl * 9 * sizeof(T), s.nodes * nl * 12);
}

template <class T>
void bm_gradient(benchmark::State& state, bool multi, int threads, bool adjoint) {
  Fixture<T> f(multi, threads);
  const int nb = f.a.model().n_beams();
  const int nw = f.g.n_wfs();
  for (auto _ : state) {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (int b = 0; b < nb; ++b) {
      if (adjoint)
        f.a.model().gradient(b % nw).apply_adjoint(f.slopes[b], f.nodes[b]);
      else
        f.a.model().gradient(b % nw).apply(f.nodes[b], f.slopes[b]);
    }
    benchmark::ClobberMemory();
  }
  const Sizes s = sizes(f.g);
  const double os1 = f.g.oversampling() + 1;
  set_counters(state, (s.valid * 4 * os1 + 2 * s.valid) * sizeof(T), s.valid * 4 * os1 * 2);
}

template <class T>
void bm_laplacian_normal(benchmark::State& state, bool multi, int threads) {
  Fixture<T> f(multi, threads);
  Vec<T> t(f.x.size());
  const int nl = f.g.n_layers();
  for (auto _ : state) {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (int l = 0; l < nl; ++l) {
      const Index off = f.g.layer_offset(l);
      f.a.regulariser().apply_layer(l, f.x.data() + off, t.data() + off);
      f.a.regulariser().apply_layer(l, t.data() + off, f.y.data() + off);
    }
    benchmark::ClobberMemory();
  }
  const double n = double(f.g.n_unknowns());
  set_counters(state, n * 4 * sizeof(T), n * 12);
}

template <class T>
void bm_normal(benchmark::State& state, bool multi, int threads) {
  Fixture<T> f(multi, threads);
  for (auto _ : state) {
    f.a.apply(f.x, f.y);
    benchmark::ClobberMemory();
  }
  const Sizes s = sizes(f.g);
  const double n = double(f.g.n_unknowns());
  const double os1 = f.g.oversampling() + 1;
  set_counters(state, (s.nodes * f.g.n_layers() * 14 + s.valid * 8 * os1 + n * 4) * sizeof(T),
               s.nodes * f.g.n_layers() * 20 + s.valid * 16 * os1 + n * 14);
}

void register_all() {
  for (bool multi : {false, true}) {
    for (int threads : {1, 2}) {
      const std::string tag =
          std::string(multi ? "multi" : "single") + "/threads:" + std::to_string(threads);
      auto reg = [&](const std::string& name, auto fn) {
        benchmark::RegisterBenchmark((name + "/" + tag).c_str(), fn)
            ->Unit(benchmark::kMicrosecond)
            ->UseRealTime();
      };
      reg("BM_H<double>", [=](benchmark::State& s) { bm_ray_trace<double>(s, multi, threads); });
      reg("BM_H<float>", [=](benchmark::State& s) { bm_ray_trace<float>(s, multi, threads); });
      reg("BM_Ht<double>",
          [=](benchmark::State& s) { bm_ray_trace_adjoint<double>(s, multi, threads); });
      reg("BM_Ht<float>",
          [=](benchmark::State& s) { bm_ray_trace_adjoint<float>(s, multi, threads); });
      reg("BM_G<double>",
          [=](benchmark::State& s) { bm_gradient<double>(s, multi, threads, false); });
      reg("BM_G<float>",
          [=](benchmark::State& s) { bm_gradient<float>(s, multi, threads, false); });
      reg("BM_Gt<double>",
          [=](benchmark::State& s) { bm_gradient<double>(s, multi, threads, true); });
      reg("BM_Gt<float>",
          [=](benchmark::State& s) { bm_gradient<float>(s, multi, threads, true); });
      reg("BM_LtL<double>",
          [=](benchmark::State& s) { bm_laplacian_normal<double>(s, multi, threads); });
      reg("BM_LtL<float>",
          [=](benchmark::State& s) { bm_laplacian_normal<float>(s, multi, threads); });
      reg("BM_A<double>", [=](benchmark::State& s) { bm_normal<double>(s, multi, threads); });
      reg("BM_A<float>", [=](benchmark::State& s) { bm_normal<float>(s, multi, threads); });
    }
  }
}

}  // namespace
}  // namespace tomo

int main(int argc, char** argv) { return tomo::bench::run(argc, argv, tomo::register_all); }
