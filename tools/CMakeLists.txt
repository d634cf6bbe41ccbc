# The top layer: the evaluators of the paper's results, the tomo program and the C example.
# Everything here may use every layer below.
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Boost REQUIRED)
# The evaluators go into the Python module (a shared object) too.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# tomo_alloc_counter: a counting global allocator for programs that report allocations per
# frame (tomo run, the tests).
add_library(tomo_alloc_counter OBJECT alloc_counter/alloc_counter.cpp)
target_include_directories(tomo_alloc_counter PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tomo_alloc_counter PRIVATE tomo_flags tomo_warnings)

# tomo_analytic: the dense analytic tomographic error (paper Section 2.C), for small cases.
add_library(tomo_analytic analytic/analytic.cpp)
target_link_libraries(tomo_analytic PUBLIC tomo_engine PRIVATE Boost::headers tomo_warnings)

# tomo_moao: the end-to-end MOAO simulation (Strehl over the field, single vs multi time-step).
add_library(tomo_moao moao/moao.cpp)
target_link_libraries(tomo_moao PUBLIC tomo_engine tomo_estimation PRIVATE tomo_sim tomo_warnings)

# tomo_wind: tomo wind's run (simulated telemetry, reconstructed, into the wind estimator of
# tomo_estimation).
add_library(tomo_wind wind/wind.cpp)
target_link_libraries(tomo_wind PUBLIC tomo_estimation PRIVATE tomo_sim tomo_warnings)

# tomo_slodar: tomo slodar's run (simulated telemetry into the SLODAR profile of
# tomo_estimation).
add_library(tomo_slodar slodar/slodar.cpp)
target_link_libraries(tomo_slodar PUBLIC tomo_estimation PRIVATE tomo_sim tomo_warnings)

# tomo_summaries: the JSON summaries of the evaluations (analytic, moao, wind, slodar), for the tomo
# subcommands' --json and the Python module.
add_library(tomo_summaries summaries/summaries.cpp)
target_link_libraries(tomo_summaries PUBLIC tomo_analytic tomo_moao tomo_wind tomo_slodar
                      nlohmann_json::nlohmann_json PRIVATE tomo_warnings)

# tomo: one program, one subcommand per file in tomo/ (each registers itself).
file(GLOB TOMO_SUBCOMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tomo/*.cpp)
add_executable(tomo ${TOMO_SUBCOMMANDS})
target_link_libraries(tomo PRIVATE tomo_engine tomo_c tomo_sim tomo_io tomo_summaries
                      tomo_alloc_counter CLI11::CLI11 nlohmann_json::nlohmann_json tomo_warnings)
# CLI11, nlohmann/json and Eigen are parsed once for the subcommands, not in each of them.
target_precompile_headers(tomo PRIVATE <CLI/CLI.hpp> <nlohmann/json.hpp> <Eigen/Core>)

# rtc_example: a C99 program driving the reconstructor through the C interface.
add_executable(rtc_example c_example/rtc_example.c)
set_target_properties(rtc_example PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_link_libraries(rtc_example PRIVATE tomo_c m tomo_warnings)
