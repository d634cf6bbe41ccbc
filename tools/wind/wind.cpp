#include "tools/wind/wind.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"

namespace tomo::wind {

void check_counts(const Options& o) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("wind: " + what); };
  auto count = [&](const char* name, int v, int min) {
    if (v < min || v > kMaxFrames)
      fail(std::string(name) + " = " + std::to_string(v) + ": expected " + std::to_string(min) +
           " to " + std::to_string(kMaxFrames));
  };
  count("frames", o.frames, 2);
  count("burn_in", o.burn_in, 0);
  if (o.iterations < 1 || o.iterations > kMaxIterations)
    fail("iterations = " + std::to_string(o.iterations) + ": expected 1 to " +
         std::to_string(kMaxIterations));
  if (o.sim_oversampling < 1 || o.sim_oversampling > sim::kMaxSimOversampling)
    fail("sim_oversampling = " + std::to_string(o.sim_oversampling) + ": expected 1 to " +
         std::to_string(sim::kMaxSimOversampling));
}

Result estimate_winds(const SystemGeometry& g_in, const AtmosphereConfig& atmosphere,
                      const Options& o) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("wind: " + what); };
  check_counts(o);
  Result result;
  for (std::size_t i = 0; i < o.delays_s.size(); ++i) {
    const double s = o.delays_s[i], f = s * g_in.frame_rate_hz();
    if (!std::isfinite(f) || f < 0.5 || f >= o.frames - 0.5)
      fail("delays_s " + format_number(s) +
           " s: expected a delay that rounds to 1 to frames - 1 frames");
    const int rounded = int(std::lround(f));
    for (std::size_t k = 0; k < i; ++k)
      if (result.delays_frames[k] == rounded)
        fail("delays_s " + format_number(o.delays_s[k]) + " and " + format_number(s) +
             " s: both round to " + std::to_string(rounded) + " frames, expected distinct frames");
    result.delays_frames.push_back(rounded);
  }
  // The single time-step reconstructor: it needs no wind.
  GeometryConfig single = g_in.config();
  single.offsets_frames = {0};
  const SystemGeometry g(std::move(single));
  ReconstructorOptions ro;
  ro.iterations = o.iterations;
  ro.threads = o.threads;
  Reconstructor<float> rec(g, ro);

  LayerWindEstimator estimator(g, result.delays_frames);
  for (int l = 0; l < g.n_layers(); ++l) {
    LayerWind lw;
    lw.altitude_m = g.layers()[std::size_t(l)].altitude_m;
    lw.window_nodes = estimator.window_nodes(l);
    lw.dx_m = estimator.dx_m(l);
    lw.cn2_fraction = g.layers()[std::size_t(l)].cn2_fraction;
    for (const Layer& a : atmosphere.layers)
      if (std::abs(a.altitude_m - lw.altitude_m) < 1e-6) {
        lw.has_truth = true;
        lw.true_x_ms = a.wind_x_ms;
        lw.true_y_ms = a.wind_y_ms;
        lw.true_decay_rate_per_s = o.boiling.rate_per_s(std::hypot(a.wind_x_ms, a.wind_y_ms));
      }
    result.layers.push_back(lw);
  }

  sim::ScreenOptions so;
  so.duration_s = (o.burn_in + o.frames) / g.frame_rate_hz();
  so.boiling = o.boiling;
  sim::FrozenFlowAtmosphere atm(atmosphere, g, o.seed, so);
  const sim::ShTelemetry wfs(g, atm, o.sim_oversampling, o.seed + 1, o.noise);
  Eigen::VectorXd slopes(g.n_slopes());
  Vec<float> frame(g.n_slopes());
  for (int k = 0; k < o.burn_in + o.frames; ++k) {
    atm.advance(wfs.frame_time(k), wfs.frame_time(k));
    wfs.frame(wfs.frame_time(k), slopes);
    frame = slopes.cast<float>();
    result.frames_not_ok += rec.reconstruct(frame).ok() ? 0 : 1;
    if (o.progress) o.progress(k + 1, o.burn_in + o.frames);
    if (k < o.burn_in) continue;
    estimator.add(rec.layers());
  }
  const std::vector<PatternVelocity::Estimate> e = estimator.estimate();
  std::vector<double> rates, true_rates, fractions;
  for (int l = 0; l < g.n_layers(); ++l) {
    LayerWind& lw = result.layers[std::size_t(l)];
    lw.estimate = e[std::size_t(l)];
    rates.push_back(std::max(0.0, lw.estimate.decay_rate_per_s));
    true_rates.push_back(lw.true_decay_rate_per_s);
    fractions.push_back(lw.cn2_fraction);
  }
  result.time_step = choose_time_step(rates, fractions, g.frame_rate_hz(), o.dt_threshold,
                                      o.dt_min_fraction, o.dt_max_s);
  result.true_time_step = choose_time_step(true_rates, fractions, g.frame_rate_hz(), o.dt_threshold,
                                           o.dt_min_fraction, o.dt_max_s);
  std::vector<double> speeds, spacings;
  for (const LayerWind& lw : result.layers) {
    speeds.push_back(lw.estimate.reliable ? std::hypot(lw.estimate.vx_ms, lw.estimate.vy_ms) : 0.0);
    spacings.push_back(lw.dx_m);
  }
  result.max_steps =
      o.dt_max_steps > 0 ? o.dt_max_steps : std::max(1, int(g_in.offsets_frames().size()) - 1);
  result.previous_steps = choose_previous_steps(speeds, spacings, fractions, result.time_step,
                                                result.max_steps, o.dt_min_fraction);
  return result;
}

}  // namespace tomo::wind
