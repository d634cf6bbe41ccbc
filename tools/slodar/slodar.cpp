#include "tools/slodar/slodar.hpp"

#include <stdexcept>
#include <string>

#include "core/config.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"

namespace tomo::slodar {
namespace {

[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument("slodar: " + what); }

}  // namespace

SimResult estimate_profile(const SystemGeometry& g, const AtmosphereConfig& atmosphere,
                           const Options& options, const SimOptions& so) {
  if (so.frames < 2 || so.frames > 100'000'000)
    fail("frames = " + std::to_string(so.frames) + ": expected 2 to 100000000");
  if (so.realisations < 1 || so.realisations > 10'000 || double(so.frames) * so.realisations > 1e9)
    fail("realisations = " + std::to_string(so.realisations) +
         ": expected 1 to 10000, with frames x realisations at most 1e9");
  if (so.sim_oversampling < 1 || so.sim_oversampling > sim::kMaxSimOversampling)
    fail("sim_oversampling = " + std::to_string(so.sim_oversampling) + ": expected 1 to " +
         std::to_string(sim::kMaxSimOversampling));
  Options fit = options;
  fit.remove_mean = so.remove_mean;
  Slodar slodar(g, fit);
  sim::ScreenOptions screens;
  screens.duration_s = so.frames / g.frame_rate_hz();
  Eigen::VectorXd slopes(g.n_slopes());
  const int total = so.frames * so.realisations;
  for (int r = 0; r < so.realisations; ++r) {
    const std::uint64_t seed = so.seed + 1000 * std::uint64_t(r);
    const sim::FrozenFlowAtmosphere atm(atmosphere, g, seed, screens);
    const sim::ShTelemetry wfs(g, atm, so.sim_oversampling, seed + 1, so.noise);
    slodar.restart();  // no delayed pair across two atmospheres
    for (int k = 0; k < so.frames; ++k) {
      wfs.frame(wfs.frame_time(k), slopes);
      slodar.add(slopes);
      if (so.progress) so.progress(r * so.frames + k + 1, total);
    }
  }
  SimResult r;
  r.profile = slodar.estimate();
  if (!fit.delays_frames.empty()) {
    std::vector<double> h;
    for (const Layer& l : g.layers()) h.push_back(l.altitude_m);
    r.winds = cross_correlation_winds(slodar, h, g.frame_rate_hz());
  }
  for (const Layer& l : g.layers()) r.layer_altitude_m.push_back(l.altitude_m);
  r.on_layers = slodar.estimate(r.layer_altitude_m);
  std::vector<double> ta, tf;
  for (const Layer& l : atmosphere.layers) {
    ta.push_back(l.altitude_m);
    tf.push_back(l.cn2_fraction);
  }
  r.true_layer_fraction = map_to_layers(ta, tf, r.layer_altitude_m);
  r.true_r0_m = atmosphere.r0_m;
  return r;
}

}  // namespace tomo::slodar
