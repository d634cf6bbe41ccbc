# Google Benchmark programs. Run them from the release build, e.g.
#   build/release/bin/operators_bench --benchmark_repetitions=5
add_executable(operators_bench operators_bench.cpp)
target_link_libraries(operators_bench PRIVATE tomo_operators benchmark::benchmark tomo_warnings)
add_executable(reconstructor_bench reconstructor_bench.cpp)
target_link_libraries(reconstructor_bench PRIVATE tomo_engine benchmark::benchmark tomo_warnings)
if(TARGET tomo_wind)
  add_executable(wind_bench wind_bench.cpp)
  target_link_libraries(wind_bench PRIVATE tomo_estimation benchmark::benchmark tomo_warnings)
endif()
add_executable(fft_bench fft_bench.cpp)
target_link_libraries(fft_bench PRIVATE tomo_fft benchmark::benchmark tomo_warnings)
