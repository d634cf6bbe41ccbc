// The cost of wind estimation beside a running reconstructor: LayerWindEstimator::add (the
// windows of one frame's reconstructed layers into the correlation sums) on the ELT cases,
// with the default four delays (25 to 200 ms at 800 Hz), one thread. The layers are a fixed
// random vector: the cost does not depend on the values.
#include <benchmark/benchmark.h>

#include "bench/main.hpp"
#include "core/config.hpp"
#include "estimation/wind.hpp"

namespace tomo {
namespace {

void BM_WindEstimatorAdd(benchmark::State& state, const std::string& preset) {
  const SystemGeometry g = load_config(preset, {"time_offsets.dt_s=[]"});
  wind::LayerWindEstimator est(g, {20, 40, 80, 160});
  const Vec<float> x = Vec<float>::Random(g.n_unknowns());
  for (int k = 0; k < 161; ++k) est.add(x);  // every delay has pairs from here on
  for (auto _ : state) est.add(x);
  state.counters["layers"] = est.n_layers();
  state.counters["window_nodes"] = est.window_nodes(0);
}

}  // namespace
}  // namespace tomo

int main(int argc, char** argv) {
  return tomo::bench::run(argc, argv, [] {
    for (const char* preset : {"elt_8lgs_narrow", "elt_8lgs_wide"})
      benchmark::RegisterBenchmark((std::string("BM_WindEstimatorAdd/") + preset).c_str(),
                                   tomo::BM_WindEstimatorAdd, std::string(preset))
          ->Unit(benchmark::kMillisecond);
  });
}
