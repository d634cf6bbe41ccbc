// The main() of the benchmark programs: registers the cases built at run time (they need
// the configuration presets), then hands over to Google Benchmark.
#pragma once

#include <benchmark/benchmark.h>

namespace tomo::bench {

template <class Register>
int run(int argc, char** argv, Register&& register_all) {
  register_all();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

}  // namespace tomo::bench
