// tomo slodar's run: frozen-flow telemetry simulated for a configuration into Slodar
// (estimation/slodar.hpp, the method), the profile against the simulated one.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "core/config.hpp"
#include "estimation/slodar.hpp"

namespace tomo::slodar {

// A SLODAR run on simulated telemetry: frozen-flow frames of g from `atmosphere` (the truth),
// with noise, into Slodar; the profile on its altitudes, and fitted at g's reconstruction
// layers, beside the truth moved onto them by map_to_layers.
struct SimOptions {
  int frames = 4000;  // per realisation
  // Independent atmospheres (seeds seed + 1000 r), their frames averaged together: with
  // frozen flow, the frames of one realisation see only the strip of screen the wind brings,
  // and the covariances' large scales (the outer scale's) converge with the strips' number.
  int realisations = 1;
  std::uint64_t seed = 1;
  int sim_oversampling = 2;
  bool noise = true;  // the simulated slopes have no static part: estimate_profile sets
                      // Options::remove_mean from `remove_mean` here
  bool remove_mean = false;
  std::function<void(int done, int total)> progress;
};
struct SimResult {
  Profile profile;                          // on the fit's altitudes
  Profile on_layers;                        // fitted at g's reconstruction layers
  std::vector<CrossCorrelationWind> winds;  // at g's layers, with Options::delays_frames
  std::vector<double> layer_altitude_m, true_layer_fraction;
  double true_r0_m = 0.0;
};
SimResult estimate_profile(const SystemGeometry& g, const AtmosphereConfig& atmosphere,
                           const Options& options, const SimOptions& sim);

}  // namespace tomo::slodar
