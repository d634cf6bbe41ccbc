#include "tools/tomo/run_estimate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <optional>

#include "core/types.hpp"
#include "estimation/online.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"
#include "tools/tomo/study.hpp"

namespace tomo::cli {
namespace {

double mean(const std::vector<double>& v, std::size_t from, std::size_t to) {
  to = std::min(to, v.size());
  if (to <= from) return 0.0;
  return std::accumulate(v.begin() + std::ptrdiff_t(from), v.begin() + std::ptrdiff_t(to), 0.0) /
         double(to - from);
}

}  // namespace

nlohmann::json run_estimate(const Configuration& c, const ReconstructorOptions& ro,
                            const EstimateRunOptions& o) {
  const SystemGeometry& g = c.geometry;
  if (o.change_frame < 1 || o.change_frame >= o.frames)
    throw ConfigError("--change-frame", std::to_string(o.change_frame),
                      "a frame from 1 to --frames - 1 (" + std::to_string(o.frames - 1) + ")");
  if (!(o.change_factor > 0) || o.change_factor > 10)
    throw ConfigError("--change-factor", format_number(o.change_factor),
                      "a factor > 0, at most 10");
  if (!std::isfinite(o.change_deg))
    throw ConfigError("--change-deg", format_number(o.change_deg), "a finite angle");
  OnlineEstimatorOptions eo;
  eo.window_s = o.window_s;
  eo.feed_every = o.feed_every;
  eo.delays_s.clear();
  for (double ms : o.delays_ms) eo.delays_s.push_back(ms * 1e-3);
  eo.ring_frames = 4096;

  // The truth: the configuration's atmosphere, every layer's wind turned and scaled at the
  // change frame.
  const double t_change = o.change_frame / g.frame_rate_hz();
  std::vector<std::pair<double, double>> new_winds;
  double fastest = 0.0;
  for (const Layer& l : c.atmosphere.layers) {
    const double a = o.change_deg * kDeg, f = o.change_factor;
    const double x = f * (std::cos(a) * l.wind_x_ms - std::sin(a) * l.wind_y_ms);
    const double y = f * (std::sin(a) * l.wind_x_ms + std::cos(a) * l.wind_y_ms);
    new_winds.emplace_back(x, y);
    fastest = std::max({fastest, std::hypot(x, y), std::hypot(l.wind_x_ms, l.wind_y_ms)});
  }
  sim::ScreenOptions so;
  so.duration_s = o.frames / g.frame_rate_hz();
  so.min_speed_ms = fastest;
  sim::FrozenFlowAtmosphere atm(c.atmosphere, g, o.seed, so);
  for (int l = 0; l < atm.n_layers(); ++l)
    atm.change_wind(l, t_change, new_winds[std::size_t(l)].first, new_winds[std::size_t(l)].second);
  const sim::ShTelemetry wfs(g, atm, o.sim_oversampling, o.seed + 1);
  // The reconstruction layer of each true layer (same altitude), for the wind errors.
  std::vector<int> truth_of(std::size_t(g.n_layers()), -1);
  for (int l = 0; l < g.n_layers(); ++l)
    for (int a = 0; a < atm.n_layers(); ++a)
      if (std::abs(atm.layer(a).altitude_m - g.layers()[std::size_t(l)].altitude_m) < 1e-6)
        truth_of[std::size_t(l)] = a;

  // Two reconstructors on the same frames, taking turns in chunks of 10 frames (which goes
  // first alternates), so that a slow spell of the machine weighs on both medians alike.
  Reconstructor<float> with(g, ro), without(g, ro);
  OnlineEstimator<float> est(with, eo);
  const Grid nodes = g.wfs()[0].nodes(g.oversampling());
  const PupilMetric metric(g, nodes);
  Eigen::VectorXd slopes(g.n_slopes());
  Vec<float> frame(g.n_slopes());
  std::vector<Eigen::VectorXd> truth(g.science().size(), Eigen::VectorXd(nodes.size()));
  std::vector<double> t_with, t_without, e_with, e_without;
  nlohmann::json windows = nlohmann::json::array();
  std::uint64_t seen = 0;
  std::optional<int> follow_winds;
  int failed = 0;
  Progress progress("tomo run --estimate: frames", o.frames, o.quiet);
  auto wind_error = [&](const OnlineEstimate& e, double t) {
    double worst = 0.0;
    for (int l = 0; l < g.n_layers(); ++l) {
      const int a = truth_of[std::size_t(l)];
      if (a < 0) continue;
      worst = std::max(worst, std::hypot(e.wind_x_ms[std::size_t(l)] - atm.wind_x_ms(a, t),
                                         e.wind_y_ms[std::size_t(l)] - atm.wind_y_ms(a, t)));
    }
    return worst;
  };
  for (int k = 0; k < o.frames; ++k) {
    const double t = wfs.frame_time(k);
    wfs.frame(t, slopes);
    frame = slopes.cast<float>();
    for (std::size_t d = 0; d < g.science().size(); ++d)
      wfs.science_phase(g.science()[d], t, nodes, truth[d]);
    auto timed = [&](Reconstructor<float>& rec, bool push) {
      const auto t0 = std::chrono::steady_clock::now();
      const FrameStatus st = rec.reconstruct(frame);
      if (push && st.ok() && !st.held) (void)est.push(frame, st.frame);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      failed += st.ok() ? 0 : 1;
      return ms;
    };
    if ((k / 10) % 2 == 0) {
      t_with.push_back(timed(with, true));
      t_without.push_back(timed(without, false));
    } else {
      t_without.push_back(timed(without, false));
      t_with.push_back(timed(with, true));
    }
    double ew = 0, eo2 = 0;
    for (std::size_t d = 0; d < g.science().size(); ++d) {
      const double a = metric.rms_nm_diff(with.science(int(d)), truth[d]);
      const double b = metric.rms_nm_diff(without.science(int(d)), truth[d]);
      ew += a * a;
      eo2 += b * b;
    }
    e_with.push_back(std::sqrt(ew / double(g.science().size())));
    e_without.push_back(std::sqrt(eo2 / double(g.science().size())));
    const OnlineEstimate e = est.latest();
    if (e.windows > seen) {
      seen = e.windows;
      // The window's winds against the truth at its last frame.
      const double err = wind_error(e, wfs.frame_time(int(e.last_frame)));
      nlohmann::json w = {{"last_frame", e.last_frame}, {"published_at_frame", k},
                          {"max_wind_error_ms", err},   {"applied", e.applied},
                          {"wind_x_ms", e.wind_x_ms},   {"wind_y_ms", e.wind_y_ms}};
      windows.push_back(w);
      if (!follow_winds && int(e.last_frame) >= o.change_frame && err <= 2.0)
        follow_winds = int(e.last_frame) - o.change_frame;
    }
    progress.update(k + 1);
  }
  progress.finish();
  const OnlineEstimate last = est.latest();

  // The science error before the change (the last 200 frames, or fewer) and the frames after
  // it until the mean over the next 50 frames is back within 10% of it.
  const std::size_t f = std::size_t(o.change_frame);
  const std::size_t span = std::min<std::size_t>(200, f);
  const double before = mean(e_with, f - span, f);
  std::optional<int> follow_error;
  for (std::size_t k = f; k + 50 <= e_with.size(); ++k)
    if (mean(e_with, k, k + 50) <= 1.1 * before) {
      follow_error = int(k - f);
      break;
    }
  const std::size_t tail = std::min<std::size_t>(200, e_with.size() - f);
  nlohmann::json j, nw = nlohmann::json::array();
  for (int a = 0; a < atm.n_layers(); ++a)
    nw.push_back({{"altitude_m", atm.layer(a).altitude_m},
                  {"wind_x_ms", new_winds[std::size_t(a)].first},
                  {"wind_y_ms", new_winds[std::size_t(a)].second}});
  const double med_with = percentile(t_with, 0.5), med_without = percentile(t_without, 0.5);
  j["change_frame"] = o.change_frame;
  j["change_deg"] = o.change_deg;
  j["change_factor"] = o.change_factor;
  j["new_winds"] = nw;
  j["window_frames"] = est.window_frames();
  j["feed_every"] = o.feed_every;
  j["delays_frames"] = est.delays_frames();
  j["windows"] = windows;
  j["frames_to_winds_within_2ms"] = follow_winds ? nlohmann::json(*follow_winds) : nlohmann::json();
  j["error_nm_before_change"] = before;
  j["frames_to_error_within_10pct"] =
      follow_error ? nlohmann::json(*follow_error) : nlohmann::json();
  j["error_nm_end"] = {{"with_estimator", mean(e_with, e_with.size() - tail, e_with.size())},
                       {"without_estimator",
                        mean(e_without, e_without.size() - tail, e_without.size())}};
  j["latency_median_ms"] = {{"with_estimator", med_with}, {"without_estimator", med_without}};
  j["latency_ratio"] = med_with / med_without;
  j["dropped_frames"] = est.dropped();
  j["consumed_frames"] = est.consumed();
  j["applied"] = last.applied;
  j["last_refusal"] = last.error;
  j["frames_failed"] = failed;
  return j;
}

}  // namespace tomo::cli
