// tomo wind's run: telemetry simulated for a configuration (frozen flow, or boiling:
// sim/atmosphere.hpp), reconstructed frame after frame, and each layer's wind and decay rate
// estimated from the reconstructed layers by LayerWindEstimator (estimation/wind.hpp, the
// method), against the simulated ones; and the reconstructor's dt chosen from the decays
// (choose_time_step).
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "core/config.hpp"
#include "core/geometry.hpp"
#include "estimation/wind.hpp"
#include "sim/atmosphere.hpp"

namespace tomo::wind {

struct Options {
  int frames = 800;   // frames correlated (after the burn-in)
  int burn_in = 200;  // frames reconstructed first (the warm-started solver settles)
  std::vector<double> delays_s = {0.025, 0.05, 0.1, 0.2};
  int iterations = 4;  // PCG iterations per frame of the (single time-step) reconstructor
  int threads = 0;
  std::uint64_t seed = 1;
  int sim_oversampling = 2;
  bool noise = true;
  sim::Boiling boiling;  // frozen flow by default
  // choose_time_step's rule: the decay ratio kept, the layers that count, the longest dt.
  double dt_threshold = 0.7, dt_min_fraction = 0.05, dt_max_s = 0.2;
  // choose_previous_steps's cap: the most past steps chosen (0: the geometry's own count of
  // past offsets, at least 1).
  int dt_max_steps = 0;
  // Called after each frame with (frames done, frames in all), on the calling thread.
  std::function<void(int done, int total)> progress;
};

struct LayerWind {
  double altitude_m = 0.0;
  PatternVelocity::Estimate estimate;
  bool has_truth = false;  // a simulated layer at this altitude
  double true_x_ms = 0.0, true_y_ms = 0.0;
  int window_nodes = 0;                // the window's side, nodes
  double dx_m = 0.0;                   // the layer's node spacing
  double true_decay_rate_per_s = 0.0;  // the simulated layer's (0: frozen flow, or no truth)
  double cn2_fraction = 0.0;           // the reconstruction layer's, as choose_time_step takes it
};

struct Result {
  std::vector<LayerWind> layers;
  std::vector<int> delays_frames;  // the delays, rounded to whole frames, in the given order
  int frames_not_ok = 0;           // frames whose FrameStatus was not ok() (none expected)
  TimeStep time_step;              // from the estimated decay rates
  TimeStep true_time_step;         // ... and from the simulated ones (boiling only)
  int max_steps = 1;               // the cap choose_previous_steps was given
  PreviousSteps previous_steps;    // from time_step and the estimated (reliable) winds
};

// Simulates frozen-flow telemetry for g (its atmosphere is the truth), reconstructs it frame
// after frame with a single time-step reconstructor (which needs no wind) on g's
// reconstruction layers, and estimates each layer's wind through the window of the aperture's
// footprint in the direction of the centre of the guide-star asterism (the mean of the WFS
// directions), where the layers are best separated. Throws std::invalid_argument on bad
// options (naming the option and its value: a delay that rounds to no whole frame, or to
// `frames` or more, two delays of one frame) or a layer whose window would be under 4 nodes.
Result estimate_winds(const SystemGeometry& g, const AtmosphereConfig& atmosphere,
                      const Options& options);
// The counts of `options` (frames, burn_in: 0 to kMaxFrames each, iterations,
// sim_oversampling), checked as estimate_winds checks them first; throws std::invalid_argument.
inline constexpr int kMaxFrames = 10'000'000;
void check_counts(const Options& options);
}  // namespace tomo::wind
