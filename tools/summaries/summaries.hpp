// The summaries of the paper's evaluations as JSON documents: what `tomo analytic`, `tomo moao`
// `tomo wind` and `tomo slodar` print with --json, and what the Python module returns (as dicts of numpy
// arrays). One place computes them, so that the two give the same numbers.
//
// Each takes a configuration and the evaluation's options, checks the options that the
// evaluation itself does not (ConfigError naming the option, the value and what was expected)
// and runs it. None changes the process's OpenMP default: `tomo moao --threads` and
// `tomo wind --threads` set it for the telemetry simulation before they call these.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "tools/moao/moao.hpp"
#include "tools/slodar/slodar.hpp"
#include "tools/wind/wind.hpp"

namespace tomo::summary {

// tomo analytic: the dense analytic error of the single and the multi time-step
// reconstructors in the configuration's science directions (tools/analytic/analytic.hpp).
struct AnalyticRequest {
  std::string regulariser = "both";  // laplacian (L^T L, the engine's), exact or both
  int threads = 0;                   // threads of the dense algebra (0: all)
  std::function<void(int done, int total)> progress;  // after each stage (AnalyticOptions)
};
nlohmann::json analytic(const SystemGeometry& g, const AnalyticRequest& request);

// tomo moao: the Strehl ratio over a field of one on-axis direction and, for each radius > 0,
// `azimuths` directions evenly spaced in angle from `angle0_deg` (these replace the
// configuration's science directions).
struct MoaoRequest {
  moao::Options sim;  // its wavelength_m and single_precision are set from the two below
  double wavelength_um = 1.65;
  std::string precision = "float";  // float or double
  std::vector<double> radii_arcsec = {0, 50, 100, 150, 200, 250, 300};
  int azimuths = 6;
  double angle0_deg = 0.0;
  // The multi time-step model's winds from tomo wind's estimator on another realisation of
  // the same atmosphere (seed + 1000) instead of the configured ones.
  bool wind_from_estimate = false;
  // The multi time-step model's dt from the same estimator's decay rates (choose_time_step,
  // estimation/wind.hpp: the largest dt that keeps the decay ratio of the layers holding at
  // least dt_min_fraction of the Cn2 at dt_threshold or above, at most dt_max_ms): its N past
  // offsets become round(j dt / N), j = 1 .. N, N chosen from the estimated winds
  // (choose_previous_steps: a layer that matters moves a node between steps), at most
  // dt_max_steps (0: the configuration's number of past offsets).
  bool dt_from_estimate = false;
  double dt_threshold = 0.7, dt_min_fraction = 0.05, dt_max_ms = 200.0;
  int dt_max_steps = 0;
  // The simulated atmosphere: "frozen", "paper" or an e-folding time in seconds
  // (sim::parse_boiling), its scale and keyframe step; sets sim.boiling.
  std::string boiling = "frozen";
  double boiling_scale = 1.0, boiling_step_ms = 10.0;
  // sim.online: the on-line model; its estimator's delays from these (ms, > 0 each).
  std::vector<double> online_delays_ms = {25, 50, 100, 200};
  // > 0: also the paper's Strehl, the PSF's peak over its light in a box of this side
  // (arcsec; the paper's: 1), against the perfect PSF's the same way ("strehl_box_*").
  double strehl_box_arcsec = 0.0;
  // > 0: also the ensquared energy in a box of this side (arcsec; the paper's on RAVEN: 0.14).
  double ee_box_arcsec = 0.0;
};
// With `raw`, the simulation's result itself too (its pictures with request.sim.images).
nlohmann::json moao(const Configuration& c, MoaoRequest request, moao::Result* raw = nullptr);

// tomo wind: each reconstruction layer's wind from the temporal correlation of the
// reconstructed layers (estimation/wind.hpp), against the simulated wind.
struct WindRequest {
  wind::Options est;  // its delays_s are set from delays_ms, rounded to whole frames
  std::vector<double> delays_ms = {25, 50, 100, 200};
  // The simulated atmosphere: "frozen", "paper" or an e-folding time in seconds
  // (sim::parse_boiling), and its scale and keyframe step; sets est.boiling.
  std::string boiling = "frozen";
  double boiling_scale = 1.0, boiling_step_ms = 10.0;
  double dt_max_ms = 200.0;  // sets est.dt_max_s
  int dt_max_steps = 0;      // sets est.dt_max_steps (0: the configuration's past offsets)
};
// With `raw`, the estimator's result itself too (its correlation maps).
nlohmann::json wind(const Configuration& c, WindRequest request, wind::Result* raw = nullptr);

// tomo slodar: the turbulence profile from the slopes' cross-covariances of pairs of WFS
// (estimation/slodar.hpp) on simulated telemetry, on its altitudes and mapped onto the
// reconstruction layers, against the simulated profile.
struct SlodarRequest {
  slodar::Options fit;  // its delays_frames are set from delays_ms
  slodar::SimOptions sim;
  // > 0 each: the delays of the winds from the slopes' temporal cross-covariances (Guesalaga
  // et al.), rounded to whole frames; empty: no winds.
  std::vector<double> delays_ms;
};
nlohmann::json slodar(const Configuration& c, const SlodarRequest& request);

}  // namespace tomo::summary
