// Pieces shared by the simulation-driven subcommands (converge, run): frozen-flow telemetry
// for a configuration, the true science-direction phase, and the error metric.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/geometry.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"

namespace tomo::cli {

// Piston-removed rms, in nm, over the pupil nodes (inside the annulus) of a science output.
class PupilMetric {
 public:
  PupilMetric(const SystemGeometry& g, const Grid& nodes);
  [[nodiscard]] double rms_nm(const Eigen::VectorXd& phase) const;
  template <class V>
  [[nodiscard]] double rms_nm_diff(const V& a, const Eigen::VectorXd& b) const {
    return rms_nm(a.template cast<double>() - b);
  }
  [[nodiscard]] Index n_pupil() const { return Index(index_.size()); }

 private:
  std::vector<Index> index_;
};

// Frozen-flow telemetry, frames 0..n-1 precomputed, and the true science phases.
struct Telemetry {
  // Frames of the configuration's atmosphere seen by its geometry.
  Telemetry(const Configuration& c, int n_frames, std::uint64_t seed, int sim_oversampling);
  std::vector<Eigen::VectorXd> slopes;                // per frame
  std::vector<std::vector<Eigen::VectorXd>> science;  // per frame, per science direction
  Grid nodes;                                         // the science output's nodes
  double build_s = 0;                                 // seconds spent simulating
};

// The stacked slopes of frame k (offset 0 first, then the past frames at the offsets).
Eigen::VectorXd stacked_slopes(const SystemGeometry& g, const Telemetry& t, int k);

}  // namespace tomo::cli
