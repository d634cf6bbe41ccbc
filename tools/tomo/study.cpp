#include "tools/tomo/study.hpp"

#include <chrono>
#include <cmath>

namespace tomo::cli {

PupilMetric::PupilMetric(const SystemGeometry& g, const Grid& nodes) {
  const double r_out = 0.5 * g.telescope().diameter_m, r_in = 0.5 * g.telescope().obstruction_m;
  for (int j = 0; j < nodes.ny; ++j)
    for (int i = 0; i < nodes.nx; ++i) {
      const double r = std::hypot(nodes.x(i), nodes.y(j));
      if (r <= r_out && r >= r_in) index_.push_back(Index(j) * nodes.nx + i);
    }
}

double PupilMetric::rms_nm(const Eigen::VectorXd& phase) const {
  double mean = 0;
  for (Index i : index_) mean += phase[i];
  mean /= double(index_.size());
  double var = 0;
  for (Index i : index_) var += (phase[i] - mean) * (phase[i] - mean);
  return std::sqrt(var / double(index_.size())) * 1e9;
}

Telemetry::Telemetry(const Configuration& c, int n_frames, std::uint64_t seed,
                     int sim_oversampling) {
  const SystemGeometry& g = c.geometry;
  const auto t0 = std::chrono::steady_clock::now();
  sim::ScreenOptions so;
  so.duration_s = n_frames / g.frame_rate_hz();
  const sim::FrozenFlowAtmosphere atm(c.atmosphere, g, seed, so);
  const sim::ShTelemetry wfs(g, atm, sim_oversampling, seed + 1);
  nodes = g.wfs()[0].nodes(g.oversampling());
  for (int k = 0; k < n_frames; ++k) {
    Eigen::VectorXd s(g.n_slopes());
    wfs.frame(wfs.frame_time(k), s);
    slopes.push_back(std::move(s));
    std::vector<Eigen::VectorXd> sci;
    for (const Direction& d : g.science()) {
      Eigen::VectorXd p(nodes.size());
      wfs.science_phase(d, wfs.frame_time(k), nodes, p);
      sci.push_back(std::move(p));
    }
    science.push_back(std::move(sci));
  }
  build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Eigen::VectorXd stacked_slopes(const SystemGeometry& g, const Telemetry& t, int k) {
  const Index n = g.n_slopes();
  Eigen::VectorXd s(n * g.n_offsets());
  for (int o = 0; o < g.n_offsets(); ++o) s.segment(o * n, n) = t.slopes[k - g.offsets_frames()[o]];
  return s;
}

}  // namespace tomo::cli
