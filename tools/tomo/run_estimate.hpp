// tomo run --estimate: the real-time reconstructor with the engine's estimator thread
// (estimation/online.hpp) on simulated telemetry whose winds change at a given frame; how
// many frames the estimated winds and the science-direction error take to follow, and the
// real-time frame with the estimator against without.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"

namespace tomo::cli {

struct EstimateRunOptions {
  int frames = 4000;           // in all
  int change_frame = 1600;     // the truth's winds change before this frame
  double change_deg = 30.0;    // every layer's wind turns by this angle...
  double change_factor = 1.2;  // ... and its speed is multiplied by this
  double window_s = 1.0;       // the estimator's
  int feed_every = 1;
  std::vector<double> delays_ms = {25, 50, 100, 200};
  std::uint64_t seed = 1;
  int sim_oversampling = 2;
  bool quiet = false;
};

// Throws ConfigError on options out of range (naming the flag).
nlohmann::json run_estimate(const Configuration& c, const ReconstructorOptions& ro,
                            const EstimateRunOptions& o);

}  // namespace tomo::cli
