// tomo wind: estimates each reconstruction layer's wind from the temporal correlation of the
// reconstructed layers on simulated frozen-flow telemetry (tools/wind/wind.hpp; the paper's
// Section 4), and compares it with the simulated wind, along (e_par) and across (e_perp) it.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "tools/tomo/command.hpp"
#include "tools/wind/wind.hpp"

namespace tomo::cli {
namespace {

struct WindCliOptions {
  CommonOptions common;
  wind::Options est;
  std::vector<double> delays_ms = {25, 50, 100, 200};
};

int run_wind(WindCliOptions o) {
  // --threads bounds the whole run: the telemetry simulation uses OpenMP's default count.
  if (o.est.threads > 0) omp_set_num_threads(o.est.threads);
  const Configuration config = o.common.load_all();
  const SystemGeometry& g = config.geometry;
  // The delays, as whole frames (what the estimator uses), ascending and distinct.
  o.est.delays_s.clear();
  std::vector<long> frames_used;
  for (double ms : o.delays_ms) {
    const double f = ms * 1e-3 * g.frame_rate_hz();
    const std::string value = std::to_string(ms) + " ms (" + std::to_string(f) + " frames at " +
                              std::to_string(g.frame_rate_hz()) + " Hz)";
    if (!std::isfinite(f) || f < 0.5 || f >= o.est.frames - 0.5)
      throw ConfigError("--delays-ms", value,
                        "delays that round to 1 to --frames - 1 whole frames");
    const long rounded = std::lround(f);
    if (std::find(frames_used.begin(), frames_used.end(), rounded) != frames_used.end())
      throw ConfigError("--delays-ms", value + ", " + std::to_string(rounded) + " frames again",
                        "delays that differ by at least one whole frame");
    frames_used.push_back(rounded);
  }
  std::sort(frames_used.begin(), frames_used.end());
  for (long f : frames_used) o.est.delays_s.push_back(double(f) / g.frame_rate_hz());
  const auto t0 = std::chrono::steady_clock::now();
  const wind::Result result = wind::estimate_winds(g, config.atmosphere, o.est);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  nlohmann::json j, layers = nlohmann::json::array();
  double e2 = 0;
  int with_truth = 0, unreliable = 0;
  for (const wind::LayerWind& w : result.layers) {
    const auto& e = w.estimate;
    std::vector<double> delays_s;
    for (int f : e.delays_frames) delays_s.push_back(f / g.frame_rate_hz());
    unreliable += e.reliable ? 0 : 1;
    nlohmann::json l = {{"altitude_m", w.altitude_m},
                        {"wind_x_ms", e.vx_ms},
                        {"wind_y_ms", e.vy_ms},
                        {"speed_ms", std::hypot(e.vx_ms, e.vy_ms)},
                        {"direction_deg", std::atan2(e.vy_ms, e.vx_ms) / kDeg},
                        {"reliable", e.reliable},
                        {"window_nodes", w.window_nodes},
                        {"dx_m", w.dx_m},
                        {"delays_s", delays_s},
                        {"shift_x_m", e.shift_x_m},
                        {"shift_y_m", e.shift_y_m},
                        {"peak_correlation", e.peak_correlation},
                        {"delay_used", e.used}};
    if (w.has_truth) {
      const wind::WindError err = wind::wind_error(e.vx_ms, e.vy_ms, w.true_x_ms, w.true_y_ms);
      l["true_wind_x_ms"] = w.true_x_ms;
      l["true_wind_y_ms"] = w.true_y_ms;
      l["error_parallel_ms"] = err.parallel_ms;
      l["error_perpendicular_ms"] = err.perpendicular_ms;
      e2 += err.parallel_ms * err.parallel_ms + err.perpendicular_ms * err.perpendicular_ms;
      ++with_truth;
    }
    layers.push_back(l);
  }
  j["config"] = g.name();
  j["frames"] = o.est.frames;
  j["burn_in"] = o.est.burn_in;
  j["delays_s"] = o.est.delays_s;
  j["delays_frames"] = result.delays_frames;
  j["frames_not_ok"] = result.frames_not_ok;
  j["iterations_per_frame"] = o.est.iterations;
  j["noise"] = o.est.noise;
  j["seed"] = o.est.seed;
  j["layers"] = layers;
  j["rms_error_ms"] =
      with_truth > 0 ? nlohmann::json(std::sqrt(e2 / with_truth)) : nlohmann::json();
  j["seconds"] = seconds;
  if (o.common.json) {
    print_json(j);
    return 0;
  }
  std::printf("%s: winds from %d reconstructed frames (after %d), delays", g.name().c_str(),
              o.est.frames, o.est.burn_in);
  for (double s : o.est.delays_s) std::printf(" %g", s * 1e3);
  std::printf(" ms\n%10s %18s %18s %8s %8s\n", "altitude", "estimated [m/s]", "true [m/s]", "e_par",
              "e_perp");
  for (const auto& l : layers) {
    std::printf("%10.0f %8.2f %8.2f ", l["altitude_m"].get<double>(), l["wind_x_ms"].get<double>(),
                l["wind_y_ms"].get<double>());
    if (l.contains("true_wind_x_ms"))
      std::printf(" %8.2f %8.2f  %8.2f %8.2f\n", l["true_wind_x_ms"].get<double>(),
                  l["true_wind_y_ms"].get<double>(), l["error_parallel_ms"].get<double>(),
                  l["error_perpendicular_ms"].get<double>());
    else
      std::printf(" %18s\n", "(not simulated)");
  }
  if (with_truth > 0)
    std::printf("rms error %.2f m/s  (%.0f s)\n", std::sqrt(e2 / with_truth), seconds);
  if (unreliable > 0)
    std::printf("warning: %d layer(s) with no delay that moved %g nodes or more inside the "
                "search region (\"reliable\": false): try other --delays-ms\n",
                unreliable, wind::kMinShiftNodes);
  if (result.frames_not_ok > 0)
    std::printf("warning: %d frame(s) had a solver status that was not ok\n", result.frames_not_ok);
  return 0;
}

void add_wind(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<WindCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "wind",
      "estimate each layer's wind from the temporal correlation of the reconstructed layers");
  o->common.add_to(*sub);
  wind::Options& s = o->est;
  sub->add_option("--frames", s.frames, "frames correlated (after the burn-in)")
      ->check(CLI::Range(2, 1000000));
  sub->add_option("--burn-in", s.burn_in, "frames reconstructed before the correlation starts")
      ->check(CLI::Range(0, 1000000));
  sub->add_option("--delays-ms", o->delays_ms, "correlation delays, ms (comma-separated)")
      ->delimiter(',')
      ->check(CLI::PositiveNumber);
  sub->add_option("--iterations", s.iterations, "PCG iterations per frame")
      ->check(CLI::PositiveNumber);
  sub->add_option("--threads", s.threads, "OpenMP threads (0: all)")->check(CLI::NonNegativeNumber);
  sub->add_option("--seed", s.seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", s.sim_oversampling,
                  "WFS phase samples per subaperture side")
      ->check(CLI::PositiveNumber);
  sub->add_flag("!--no-noise", s.noise, "noise-free slopes");
  sub->callback([o, &exit_code] { exit_code = run_wind(*o); });
}
const bool registered = register_subcommand(&add_wind);

}  // namespace
}  // namespace tomo::cli
