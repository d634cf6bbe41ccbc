find_package(GTest REQUIRED)
include(GoogleTest)

add_library(tomo_test_support INTERFACE)
target_include_directories(tomo_test_support INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(tomo_test_support INTERFACE GTest::gtest GTest::gtest_main tomo_warnings
                      tomo_flags OpenMP::OpenMP_CXX Eigen3::Eigen)

# One precompiled header for every test program: GoogleTest and Eigen, parsed once instead of
# in every test (the test programs share its flags: tomo_test_support).
add_library(tomo_test_pch OBJECT support/pch.cpp)
target_link_libraries(tomo_test_pch PRIVATE tomo_test_support)
target_precompile_headers(tomo_test_pch PRIVATE <gtest/gtest.h> <Eigen/Core> <Eigen/Cholesky>
                          <Eigen/Eigenvalues> <cmath> <string> <vector>)

# The layers: no include points up a layer (cmake/check_layers.cmake).
add_test(NAME layering COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
         -DTABLE=${CMAKE_BINARY_DIR}/layers.txt -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
set_tests_properties(layering PROPERTIES PASS_REGULAR_EXPRESSION "all pointing down"
                     LABELS layering)
# and the check refuses an upward include (a two-layer tree in tests/data/layering).
add_test(NAME layering_refuses_upward_include COMMAND ${CMAKE_COMMAND}
         -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/data/layering
         -DTABLE=${CMAKE_CURRENT_SOURCE_DIR}/data/layering/layers.txt
         -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
set_tests_properties(layering_refuses_upward_include PROPERTIES PASS_REGULAR_EXPRESSION
  "low/a.hpp:[ \n]+#include[ \n]+\"high/b.hpp\"[ \n]+points[ \n]+at[ \n]+high/.*layering: 1 include"
  LABELS layering)

# Labels: each test carries the folder of what it tests (core, fft, operators, ...,
# tools), `cli` for the tomo program and the C example, `layering` for the include check; the
# Monte Carlo and long convergence tests (slow_tests.cmake) `slow` as well. A quick run leaves
# them out:
#   ctest --preset release -LE slow
#
# tomo_add_test(dir/name LIBS...): builds tests/dir/name_test.cpp into name_test and registers
# each of its tests with CTest, labelled dir.
function(tomo_add_test path)
  get_filename_component(name ${path} NAME)
  get_filename_component(dir ${path} DIRECTORY)
  add_executable(${name}_test ${path}_test.cpp)
  target_link_libraries(${name}_test PRIVATE tomo_test_support ${ARGN})
  target_precompile_headers(${name}_test REUSE_FROM tomo_test_pch)
  gtest_discover_tests(${name}_test DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "TOMO_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
                       LABELS ${dir})
endfunction()

tomo_add_test(core/config tomo_core)
tomo_add_test(core/geometry tomo_core)
tomo_add_test(core/spot tomo_core)
tomo_add_test(operators/adjoint tomo_operators)
tomo_add_test(operators/exactness tomo_operators)
tomo_add_test(operators/dense_assembly tomo_operators)
tomo_add_test(operators/normal_operator tomo_operators)
tomo_add_test(operators/laplacian tomo_operators)
tomo_add_test(operators/data_term tomo_operators)
tomo_add_test(preconditioners/preconditioners tomo_preconditioners tomo_alloc_counter)
tomo_add_test(preconditioners/preconditioner tomo_preconditioners)
tomo_add_test(engine/pcg tomo_engine)
tomo_add_test(engine/slope_history tomo_engine)
tomo_add_test(engine/warm_start tomo_engine)
tomo_add_test(engine/reconstructor tomo_engine tomo_sim)
target_link_libraries(reconstructor_test PRIVATE tomo_alloc_counter)
tomo_add_test(estimation/online tomo_estimation tomo_sim tomo_alloc_counter)
tomo_add_test(sim/phase_screen tomo_sim)
tomo_add_test(sim/telemetry tomo_sim tomo_operators)
tomo_add_test(sim/boiling tomo_sim)
tomo_add_test(io/fits tomo_io)

# The command-line program: the subcommands answer with the documented JSON keys.
if(TOMO_BUILD_TOOLS)
  # tomo_refusal_test(NAME STATUS REGEX ARG...): `tomo ARG...` must exit with STATUS (2 for a
  # configuration or option error, 1 for another refusal; never a crash, which a bare
  # PASS_REGULAR_EXPRESSION or WILL_FAIL would let pass) and print a message matching REGEX.
  function(tomo_refusal_test name status regex)
    add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} -DCOMMAND=$<TARGET_FILE:tomo>
             "-DARGS=${ARGN}" -DEXPECT_STATUS=${status}
             -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_status.cmake)
    set_tests_properties(${name} PROPERTIES
                         PASS_REGULAR_EXPRESSION "exit status ${status} as expected.*${regex}")
  endfunction()
  add_test(NAME tomo_info_json COMMAND tomo info small --json)
  set_tests_properties(tomo_info_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"layers\".*\"altitude_m\".*\"dx_m\".*\"nx\".*\"ny\".*\"n_slopes\".*\"n_unknowns\".*\"time_offsets_frames\".*\"wfs\".*\"n_valid_subapertures\"")
  add_test(NAME tomo_info_fourier_grid COMMAND tomo info elt_8lgs_ring300 --json)
  set_tests_properties(tomo_info_fourier_grid PROPERTIES PASS_REGULAR_EXPRESSION
    "\"fourier_grid\": \\[[ \n]*400,[ \n]*400[ \n]*\\]")
  find_package(Git QUIET)
  add_test(NAME tomo_version COMMAND ${CMAKE_COMMAND} -DTOMO=$<TARGET_FILE:tomo>
           -DVERSION=${PROJECT_VERSION} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DGIT=${GIT_EXECUTABLE}
           -P ${CMAKE_CURRENT_SOURCE_DIR}/check_commit.cmake)
  tomo_refusal_test(tomo_info_bad_key 2 "telescope.diamter_m.*unknown key"
                    info small --set telescope.diamter_m=3)
  tomo_refusal_test(tomo_run_bad_preconditioner 105 "--preconditioner.*got 'cg', expected fd, jacobi, none or fd-coarse"
                    run small --preconditioner cg)
  tomo_refusal_test(tomo_converge_short_transient 2
                    "--transient-frames.*got 1, expected 0 \\(none\\) or more than the history's depth"
                    converge small --transient-frames 1)
endif()

# The C interface, and the C example program run through it.
tomo_add_test(c_api/c_api tomo_c tomo_sim)
if(TOMO_BUILD_TOOLS)
  add_test(NAME c_example COMMAND rtc_example small 50)
endif()
tomo_add_test(tools/analytic tomo_analytic tomo_sim)
target_link_libraries(c_api_test PRIVATE tomo_alloc_counter)
if(TOMO_BUILD_TOOLS)
  add_test(NAME tomo_analytic_json COMMAND tomo analytic small --json)
  set_tests_properties(tomo_analytic_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"exact_prior\".*\"multi\".*\"sigma_geo_nm\".*\"sigma_noise_nm\".*\"sigma_tomo_nm\".*\"multi\".*\"sigma_tomo_nm\".*\"single\".*\"sigma_tomo_nm\"")
  tomo_refusal_test(tomo_analytic_refuses_large 1
                    "too large for dense matrices.*n_unknowns = [0-9]+.*GiB"
                    analytic elt_8lgs_ring300)
endif()

# tomo run and tomo converge answer with the keys their issues name (tiny runs on `small`).
if(TOMO_BUILD_TOOLS)
  add_test(NAME tomo_run_json COMMAND tomo run small --frames 30 --telemetry-frames 30 --json)
  set_tests_properties(tomo_run_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"allocations_per_frame\": 0.0.*\"error_rel_converged\".*\"iteration_ms\".*\"iterations_per_frame\".*\"latency_ms\".*\"max\".*\"median\".*\"p99\".*\"p999\".*\"n_unknowns\"")
  # The estimator thread beside the reconstructor, the winds changing at frame 750 of RAVEN.
  add_test(NAME tomo_run_estimate_json COMMAND tomo run raven --estimate --frames 1000
           --change-frame 750 --threads 1 --estimate-delays-ms 40,100,200 --json --quiet)
  set_tests_properties(tomo_run_estimate_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"applied\": [1-9].*\"change_frame\": 750.*\"consumed_frames\".*\"dropped_frames\".*\"frames_to_error_within_10pct\".*\"frames_to_winds_within_2ms\".*\"latency_median_ms\".*\"with_estimator\".*\"without_estimator\".*\"windows\": \\[.*\"max_wind_error_ms\"")
  tomo_refusal_test(tomo_run_estimate_change_after_the_end 2
                    "--change-frame.*1000.*expected a frame from 1 to --frames - 1"
                    run raven --estimate --frames 1000 --change-frame 1000)
  # A short soak through the C interface: corrupted input and updates from another thread,
  # no allocation on the real-time thread, no non-finite output, every return code expected
  # (exit status 0; the drift limit is loose over so short a quiet tail).
  add_test(NAME tomo_soak_short COMMAND tomo soak small --frames 6000 --telemetry-frames 200
                                        --update-every 1000 --quiet-tail 1000 --max-drift 1
                                        --threads 1 --json --quiet)
  set_tests_properties(tomo_soak_short PROPERTIES PASS_REGULAR_EXPRESSION
    "\"allocations_realtime_thread\": 0,.*\"nonfinite_outputs\": 0,.*\"ok\": true.*\"unexpected_return_codes\": 0")
  # A wisdom file: made by the first run, read by the second; a file of another kind refused.
  set(wisdom "${CMAKE_CURRENT_BINARY_DIR}/tomo_run_wisdom_float")
  add_test(NAME tomo_run_wisdom_clean COMMAND ${CMAKE_COMMAND} -E rm -f "${wisdom}" "${wisdom}.lock")
  set_tests_properties(tomo_run_wisdom_clean PROPERTIES FIXTURES_SETUP run_wisdom_clean)
  add_test(NAME tomo_run_wisdom COMMAND tomo run small --frames 5 --telemetry-frames 5
           --burn-in 0 --fft-wisdom "${wisdom}" --json)
  set_tests_properties(tomo_run_wisdom PROPERTIES PASS_REGULAR_EXPRESSION
    "\"fft_plan\": \"wisdom\".*\"fft_wisdom\": \"[^\"]*tomo_run_wisdom_float\""
    FIXTURES_SETUP run_wisdom FIXTURES_REQUIRED run_wisdom_clean)
  tomo_refusal_test(tomo_run_wisdom_wrong_precision 1
                    "tomo_run_wisdom_float': not FFTW wisdom for double precision"
                    run small --frames 5 --telemetry-frames 5 --burn-in 0 --precision double
                    --fft-wisdom "${wisdom}")
  set_tests_properties(tomo_run_wisdom_wrong_precision PROPERTIES FIXTURES_REQUIRED run_wisdom)
  # No lock file beside the wisdom file (the engine's own is in the temporary folder), and
  # paths that cannot be a wisdom file refused before anything is created.
  add_test(NAME tomo_run_wisdom_no_lock_beside COMMAND ${CMAKE_COMMAND} -DFILE=${wisdom}.lock
           -P ${CMAKE_CURRENT_SOURCE_DIR}/check_absent.cmake)
  set_tests_properties(tomo_run_wisdom_no_lock_beside PROPERTIES FIXTURES_REQUIRED run_wisdom)
  tomo_refusal_test(tomo_run_wisdom_in_no_folder 1 "no folder '/nonexistent-folder'"
                    run small --frames 5 --telemetry-frames 5 --burn-in 0
                    --fft-wisdom /nonexistent-folder/w)
  tomo_refusal_test(tomo_run_wisdom_a_folder 1 "not a regular file"
                    run small --frames 5 --telemetry-frames 5 --burn-in 0
                    --fft-wisdom ${CMAKE_CURRENT_BINARY_DIR})
  # Counts: bounded before anything is built (a thread count the OpenMP runtime would not
  # survive, a frame count whose sums overflowed), the bounds printed as the numbers they are;
  # an unknown subcommand named.
  tomo_refusal_test(tomo_run_too_many_threads 105 "--threads: got 100000, expected 0 to [0-9]+\n"
                    run small --threads 100000)
  tomo_refusal_test(tomo_run_frames_overflow 105
                    "--frames: got 2000000000, expected 1 to 10000000\n"
                    run small --frames 2000000000 --telemetry-frames 2000000000)
  tomo_refusal_test(tomo_moao_bad_wavelength 105 "--wavelength-um: got '-1', expected a finite number > 0"
                    moao small --wavelength-um -1)
  tomo_refusal_test(tomo_unknown_subcommand 109 "unknown subcommand 'frobnicate' \\(the subcommands: .*run"
                    frobnicate small)
  # A double run with the FD preconditioner in float: float plans, so the float wisdom file.
  add_test(NAME tomo_run_fd_in_float COMMAND tomo run small --frames 5 --telemetry-frames 5
           --burn-in 0 --precision double --fd-in-float --fft-wisdom "${wisdom}" --json)
  set_tests_properties(tomo_run_fd_in_float PROPERTIES FIXTURES_REQUIRED run_wisdom
    PASS_REGULAR_EXPRESSION "\"fd_precision\": \"float\".*\"precision\": \"double\"")
  tomo_refusal_test(tomo_run_fd_in_float_needs_fd 2
                    "'--fd-in-float': got '--preconditioner jacobi', expected --preconditioner fd"
                    run small --frames 5 --telemetry-frames 5 --burn-in 0 --precision double
                    --fd-in-float --preconditioner jacobi)
  add_test(NAME tomo_jitter_json COMMAND tomo jitter --frames 50 --work-ms 0.2 --threads 2 --json)
  set_tests_properties(tomo_jitter_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"latency_ms\".*\"max\".*\"median\".*\"p99\".*\"p999\".*\"p999_over_median\"")
  add_test(NAME tomo_jitter_memory_json COMMAND tomo jitter --frames 50 --work-ms 0.2 --threads 2
           --memory-mib 1 --json)
  set_tests_properties(tomo_jitter_memory_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"latency_ms\".*\"median\".*\"memory_mib\": 1.0.*\"p999_over_median\"")
  add_test(NAME tomo_converge_json COMMAND tomo converge small --frames 2 --burn-in 1
           --cold-frames 1 --cold-iterations 3 --warm-max-fd 2 --warm-max 2 --json)
  set_tests_properties(tomo_converge_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"fd\".*\"advected\".*\"error_nm\".*\"iterations_to_1pct\".*\"cold\".*\"error_nm\".*\"iterations_to_1pct\".*\"previous\".*\"error_nm\".*\"iterations_to_1pct\".*\"jacobi\".*\"none\"")
  add_test(NAME tomo_run_coarse_layer_spacings_json COMMAND tomo run small --preconditioner
           fd-coarse --coarse-layer-spacings 2,3 --frames 5 --json --quiet)
  set_tests_properties(tomo_run_coarse_layer_spacings_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"coarse_layer_spacings\": \\[[ \n]*2,[ \n]*3[ \n]*\\],[ \n]*\"coarse_spacing\": null")
  add_test(NAME tomo_run_coarse_layer_spacings_count COMMAND tomo run small --preconditioner
           fd-coarse --coarse-layer-spacings 2 --frames 5 --quiet)
  set_tests_properties(tomo_run_coarse_layer_spacings_count PROPERTIES PASS_REGULAR_EXPRESSION
    "coarse_layer_spacings: got 1 values, expected 2 \\(one per layer\\)")
  add_test(NAME tomo_run_coarse_layer_spacings_range COMMAND tomo run small --preconditioner
           fd-coarse --coarse-layer-spacings 2,1 --frames 5 --quiet)
  set_tests_properties(tomo_run_coarse_layer_spacings_range PROPERTIES PASS_REGULAR_EXPRESSION
    "--coarse-layer-spacings: got 1, expected 2 to 1024")
  add_test(NAME tomo_converge_transient_json COMMAND tomo converge small --frames 2 --burn-in 1
           --cold-frames 1 --cold-iterations 3 --warm-max-fd 1 --preconditioners fd,fd-coarse
           --transient-frames 40 --transient-every 5 --transient-window 2
           --start-iterations 5 --json)
  set_tests_properties(tomo_converge_transient_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"fd\".*\"transient\".*\"lead_frames\": 80.*\"start\".*\"frames_to_1pct\".*\"frames_to_1pct_uninterrupted\".*\"start_iterations\": 5.*\"update\".*\"frames_to_1pct\".*\"frames_to_1pct_uninterrupted\".*\"update_wind_ms\": 5.0.*\"fd-coarse\".*\"transient\".*\"start\".*\"frames_to_1pct\"")
endif()

# The end-to-end MOAO simulation (tools/moao) and tomo moao.
if(TOMO_BUILD_TOOLS)
  tomo_add_test(tools/moao tomo_moao tomo_sim)
  add_test(NAME tomo_moao_json COMMAND tomo moao small --frames 10 --burn-in 5 --radii 0,10
           --threads 2 --json)
  set_tests_properties(tomo_moao_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"field\".*\"k_sr\".*\"radius_arcsec\".*\"strehl_multi\".*\"strehl_single\".*\"mean\".*\"k_sr\".*\"strehl_multi\".*\"strehl_single\".*\"time_offsets_frames\"")
  # The paired steady-state check: its keys, and k_SR's change against the main pair.
  add_test(NAME tomo_moao_check_json COMMAND tomo moao small --frames 10 --burn-in 5 --radii 0,10
           --threads 2 --check-burn-in 2 --json)
  set_tests_properties(tomo_moao_check_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"check\": {[ \n]*\"burn_in\": 2,.*\"field\": \\[.*\"k_sr\".*\"iterations_per_frame\": 4,[ \n]*\"k_sr_over_radii_change\": -?[0-9].*\"mean\": {.*\"k_sr_over_radii\"")
  tomo_refusal_test(tomo_moao_check_burn_in_past_the_start 1 "check_burn_in = 6: expected -1"
                    moao small --frames 2 --burn-in 5 --check-burn-in 6)
  add_test(NAME tomo_moao_wind_from_estimate COMMAND tomo moao small --frames 10 --burn-in 5
           --radii 0 --threads 2 --wind-from-estimate --json)
  set_tests_properties(tomo_moao_wind_from_estimate PROPERTIES PASS_REGULAR_EXPRESSION
    "\"model_winds\": \\[.*\"altitude_m\".*\"reliable\".*\"wind_x_ms\".*\"wind_y_ms\"")
  # Boiling telemetry, and the multi time-step dt chosen from the estimated decays.
  # The configured dt (0.25 s, 25 frames) is replaced by the chosen one (at most 200 ms).
  # Slow: a minute under the sanitizers (the wind estimate's 1,000 boiling frames).
  add_test(NAME tomo_moao_dt_from_estimate COMMAND tomo moao small --frames 10 --burn-in 5
           --radii 0 --threads 2 --boiling paper --boiling-step-ms 50 --dt-from-estimate
           --set "time_offsets={dt_s: [0.25]}" --json)
  set_tests_properties(tomo_moao_dt_from_estimate PROPERTIES LABELS "cli;slow")
  set_tests_properties(tomo_moao_dt_from_estimate PROPERTIES PASS_REGULAR_EXPRESSION
    "\"boiling\": {[^}]*\"model\": \"paper\".*\"time_offsets_frames\": \\[[ \n]*0,[ \n]*([1-9]|1[0-9]|20)[ \n]*\\].*\"time_step\": {.*\"decay_rate_per_s\": \\[.*\"dt_ms\".*\"frames\": ([1-9]|1[0-9]|20)[,\n].*\"max_steps\": 1,.*\"previous_steps\": 1,")
  tomo_refusal_test(tomo_moao_online_option_needs_online 107 "--online-window-s requires --online"
                    moao small --online-window-s 2)
  tomo_refusal_test(tomo_moao_boiling_scale_needs_paper 2
                    "--boiling-scale.*2 with --boiling 0.1.*a scale only with --boiling paper"
                    moao small --frames 10 --boiling 0.1 --boiling-scale 2)
  # The on-line model on RAVEN: a window of 500 frames at 250 Hz, its update applied.
  add_test(NAME tomo_moao_online COMMAND tomo moao raven --frames 10 --burn-in 500 --radii 0
           --threads 2 --online --online-window-s 2 --online-delays-ms 40,100,200,400 --json)
  set_tests_properties(tomo_moao_online PROPERTIES PASS_REGULAR_EXPRESSION
    "\"field\".*\"k_sr_online\".*\"strehl_online\".*\"mean\".*\"k_sr_online\".*\"online\": {.*\"applied\": [1-9].*\"dropped_frames\": 0.*\"window_end_frames\": \\[[^]]*499[^]]*\\].*\"windows\": 1,.*\"winds\": \\[.*\"error_parallel_ms\"")
  tomo_refusal_test(tomo_moao_online_bad_delay 105 "--online-delays-ms: got '-5'"
                    moao small --online --online-delays-ms -5)
  tomo_refusal_test(tomo_moao_bad_boiling 2
                    "--boiling.*'0.1s'.*expected frozen, paper, or an e-folding time in seconds"
                    moao small --frames 10 --boiling 0.1s)
  tomo_refusal_test(tomo_moao_radius_twice 2 "--radii.*10.* given twice.*expected distinct radii"
                    moao small --radii 0,10,10)
  tomo_refusal_test(tomo_moao_needs_a_past_offset 2
                    "time_offsets.dt_s.*at least one past time offset"
                    moao small --set time_offsets.dt_s=[])
endif()

# Wind estimation (tools/wind) and tomo wind.
if(TOMO_BUILD_TOOLS)
  tomo_add_test(tools/wind tomo_wind tomo_sim tomo_alloc_counter)
  tomo_add_test(tools/slodar tomo_slodar tomo_sim tomo_alloc_counter)
  # The past steps chosen up to --dt-max-steps (the rule itself: wind_test).
  add_test(NAME tomo_wind_json COMMAND tomo wind small --frames 40 --burn-in 5 --delays-ms 10,20
           --threads 2 --dt-max-steps 4 --json)
  set_tests_properties(tomo_wind_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"layers\".*\"altitude_m\".*\"error_parallel_ms\".*\"error_perpendicular_ms\".*\"true_wind_x_ms\".*\"wind_x_ms\".*\"wind_y_ms\".*\"rms_error_ms\".*\"time_step\": {[^}]*\"dt_ms\": [0-9.]+,[^}]*\"fastest_layer\": -?[0-9],[^}]*\"max_steps\": 4,[^}]*\"previous_steps\": [1-4],")
  tomo_refusal_test(tomo_wind_bad_max_steps 105 "--dt-max-steps: Value 17 not in range 0 to 16"
                    wind small --frames 40 --dt-max-steps 17)
  add_test(NAME tomo_wind_boiling_json COMMAND tomo wind small --frames 60 --burn-in 5
           --delays-ms 10,20,40 --boiling 0.1 --threads 2 --json)
  set_tests_properties(tomo_wind_boiling_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"boiling\": {[^}]*\"model\": \"time\"[^}]*\"time_s\": 0.1[^}]*}.*\"layers\".*\"decay_fitted\": true.*\"decay_rate_per_s\".*\"true_decay_rate_per_s\": 10.0.*\"time_step\": {[^}]*\"dt_ms\"[^}]*\"threshold\": 0.7.*\"true_time_step\": {[^}]*\"dt_ms\": (29.9|30.0)")
  tomo_refusal_test(tomo_wind_bad_dt_max 105 "--dt-max-ms: got '0', expected a number from 1 to 10000"
                    wind small --frames 40 --dt-max-ms 0)
  tomo_refusal_test(tomo_wind_bad_delay 2
                    "--delays-ms.*expected delays that round to 1 to --frames - 1 whole frames"
                    wind small --frames 40 --delays-ms 1)
  tomo_refusal_test(tomo_wind_same_delay_twice 2
                    "--delays-ms.*25.5.*3 frames again.*expected delays that differ by at least one whole frame"
                    wind small --frames 40 --delays-ms 25,25.5)
  add_test(NAME tomo_slodar_json COMMAND tomo slodar raven --frames 200 --threads 2 --json)
  set_tests_properties(tomo_slodar_json PROPERTIES PASS_REGULAR_EXPRESSION
    "\"altitudes\".*\"cn2_fraction\".*\"layers\".*\"true_cn2_fraction\".*\"pairs\".*\"why_not\".*\"r0_m\".*\"true_r0_m\"")
  tomo_refusal_test(tomo_slodar_no_pair 2 "wfs.*1 WFS.*a pair of WFS in different directions"
                    slodar raven --frames 10 --set "wfs=[{x_arcsec: 0, y_arcsec: 0}]")
  tomo_refusal_test(tomo_slodar_altitudes_out_of_order 2
                    "--altitudes-km.*3 km.*expected finite altitudes >= 0, ascending"
                    slodar raven --frames 10 --altitudes-km 5,3)
endif()

# One version: project()'s, in CITATION.cff too.
add_test(NAME citation_version COMMAND ${CMAKE_COMMAND} -DFILE=${PROJECT_SOURCE_DIR}/CITATION.cff
         -DVERSION=${PROJECT_VERSION} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_version.cmake)

# The install: into a temporary prefix, then the C example and a C++ program built outside the
# tree against it (find_package, pkg-config) and run (tests/install/check_install.cmake). Not
# in a sanitizer build, whose libraries only instrumented programs can link or load.
if(TOMO_BUILD_TOOLS AND NOT TOMO_SANITIZE)
  set(python_args "")
  if(TARGET tomoao)
    set(python_args -DPYTHON=${TOMO_PYTHON} -DPYTHON_DIR=${TOMO_PYTHON_INSTALL_DIR})
  endif()
  add_test(NAME install COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR}
           -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_test
           ${python_args} -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
  set_tests_properties(install PROPERTIES LABELS install PASS_REGULAR_EXPRESSION
                       "install test: passed" TIMEOUT 600)
endif()

# tomo reconstruct over 100,000 frames: a resident memory that does not grow with the frames.
if(TOMO_BUILD_TOOLS AND TOMO_PYTHON)
  add_test(NAME reconstruct_memory COMMAND ${TOMO_PYTHON}
           ${CMAKE_CURRENT_SOURCE_DIR}/tools/replay_memory.py $<TARGET_FILE:tomo>
           ${CMAKE_CURRENT_BINARY_DIR}/replay_memory)
  set_tests_properties(reconstruct_memory PROPERTIES PASS_REGULAR_EXPRESSION "replay memory: bounded"
                       LABELS "tools;slow" TIMEOUT 600)
endif()

# tomo converge's cold-start 1% reference: the converged error of the cold frames themselves.
if(TOMO_BUILD_TOOLS AND TOMO_PYTHON)
  add_test(NAME tomo_converge_cold_reference COMMAND ${TOMO_PYTHON}
           ${CMAKE_CURRENT_SOURCE_DIR}/tools/converge_reference.py $<TARGET_FILE:tomo>)
  set_tests_properties(tomo_converge_cold_reference PROPERTIES PASS_REGULAR_EXPRESSION
                       "converge reference: passed" LABELS tools)
  # The transient against the run left uninterrupted (--transient-lead).
  add_test(NAME tomo_converge_uninterrupted COMMAND ${TOMO_PYTHON}
           ${CMAKE_CURRENT_SOURCE_DIR}/tools/converge_uninterrupted.py $<TARGET_FILE:tomo>)
  set_tests_properties(tomo_converge_uninterrupted PROPERTIES PASS_REGULAR_EXPRESSION
                       "converge uninterrupted: passed" LABELS tools)
endif()

# The Python module (python/): pytest on the module of this build, with the shared C library
# for the bit-for-bit comparison, and the quickstart of docs/python.md.
if(TARGET tomoao)
  set(python_env PYTHONPATH=$<TARGET_FILE_DIR:tomoao> TOMO_LIBTOMO_C=$<TARGET_FILE:tomo_c_shared>
                 TOMO_PROGRAM=$<TARGET_FILE:tomo>)
  add_test(NAME python COMMAND ${CMAKE_COMMAND} -E env ${python_env} ${TOMO_PYTHON} -m pytest -q
           -p no:cacheprovider ${PROJECT_SOURCE_DIR}/python/tests)
  add_test(NAME python_quickstart COMMAND ${CMAKE_COMMAND} -E env ${python_env} ${TOMO_PYTHON}
           ${PROJECT_SOURCE_DIR}/python/examples/quickstart.py)
  set_tests_properties(python python_quickstart PROPERTIES LABELS python)
endif()

# The tests added here with add_test (the tomo program and the C example): cli.
get_property(plain_tests DIRECTORY PROPERTY TESTS)
foreach(t IN LISTS plain_tests)
  get_test_property(${t} LABELS labels)
  if(NOT labels)
    set_tests_properties(${t} PROPERTIES LABELS cli)
  endif()
endforeach()
# The slow ones, relabelled after discovery (read by CTest after the discovered tests).
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
             ${CMAKE_CURRENT_SOURCE_DIR}/slow_tests.cmake)
