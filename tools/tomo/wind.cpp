// tomo wind: estimates each reconstruction layer's wind and decay rate from the temporal
// correlation of the reconstructed layers on simulated telemetry, frozen or boiling
// (estimation/wind.hpp; the paper's Section 4), compares them with the simulated ones (the
// wind along (e_par) and across (e_perp) it), and chooses the multi time-step dt from the
// decays.
#include <omp.h>

#include <cstdio>
#include <string>

#include "io/telemetry_files.hpp"
#include "tools/summaries/summaries.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"

namespace tomo::cli {
namespace {

struct WindCliOptions {
  CommonOptions common;
  summary::WindRequest request;
  std::string out;  // FITS file of the correlation maps (empty: none)
};

// The correlation maps of every layer, one image per layer (docs/file-formats.md).
void write_maps(const std::string& path, const wind::Result& r, double frame_rate_hz,
                const io::Provenance& p) {
  io::FitsWriter w(path);
  w.begin_image("", io::Pixel::kUint8, {});  // the maps are the extensions, one per layer
  io::write_provenance_keys(w, p);
  w.comment("Extensions CORR1..CORRn: per reconstruction layer, per delay, the temporal");
  w.comment("correlation map of the layer's gradients (tomo wind, docs/wind.md).");
  for (std::size_t l = 0; l < r.layers.size(); ++l) {
    const wind::LayerWind& x = r.layers[l];
    const auto& e = x.estimate;
    const std::int64_t n = std::int64_t(e.maps.size()), side = e.map_side;
    w.begin_image("CORR" + std::to_string(l + 1), io::Pixel::kFloat32, {side, side, n});
    w.key("BUNIT", "", "relative to the zero-delay correlation at zero shift");
    w.key("ALT_M", x.altitude_m, "[m] layer altitude");
    w.key("DX_M", x.dx_m, "[m] shift per pixel (the layer's node spacing)");
    w.key("FRATE", frame_rate_hz, "[Hz] frame rate: a delay of DELAYn frames is DELAYn / FRATE s");
    w.key("CENTRE", side / 2, "0-based pixel of zero shift, on both axes");
    w.key("WIND_X", e.vx_ms, "[m/s] estimated wind, x");
    w.key("WIND_Y", e.vy_ms, "[m/s] estimated wind, y");
    w.key("RELIABLE", e.reliable, "a delay moved the peak 2 nodes or more");
    w.key("DECAY", e.decay_rate_per_s, "[1/s] fitted decay rate of the peak's height");
    if (x.has_truth) {
      w.key("TRUE_X", x.true_x_ms, "[m/s] simulated wind, x");
      w.key("TRUE_Y", x.true_y_ms, "[m/s] simulated wind, y");
    }
    for (std::size_t d = 0; d < e.maps.size(); ++d) {
      w.key("DELAY" + std::to_string(d + 1), e.delays_frames[d],
            "[frames] delay of map " + std::to_string(d + 1));
      const std::vector<float> m(e.maps[d].begin(), e.maps[d].end());
      w.write(m.data(), std::int64_t(m.size()));
    }
  }
  io::write_config_extension(w, p);
  w.commit();
}

int run_wind(const WindCliOptions& o) {
  // --threads bounds the whole run: the telemetry simulation uses OpenMP's default count.
  if (o.request.est.threads > 0) omp_set_num_threads(o.request.est.threads);
  if (!o.out.empty()) io::check_output_path(o.out);  // before the simulation
  auto request = o.request;
  Progress progress("tomo wind: frames", 0, o.common.quiet);
  request.est.progress = [&progress](int done, int total) { progress.update(done, total); };
  wind::Result raw;
  const Configuration c = o.common.load_all();
  nlohmann::json j = summary::wind(c, request, &raw);
  progress.finish();
  if (!o.out.empty()) {
    write_maps(o.out, raw, c.geometry.frame_rate_hz(),
               {"tomo wind", j["config"].get<std::string>(), o.common.resolved});
    j["out"] = o.out;
  }
  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: winds from %d reconstructed frames (after %d), delays",
              j["config"].get<std::string>().c_str(), j["frames"].get<int>(),
              j["burn_in"].get<int>());
  for (double s : j["delays_s"]) std::printf(" %g", s * 1e3);
  std::printf(" ms\n%10s %18s %18s %8s %8s %12s\n", "altitude", "estimated [m/s]", "true [m/s]",
              "e_par", "e_perp", "decay [1/s]");
  int unreliable = 0;
  for (const auto& l : j["layers"]) {
    unreliable += l["reliable"].get<bool>() ? 0 : 1;
    std::printf("%10.0f %8.2f %8.2f ", l["altitude_m"].get<double>(), l["wind_x_ms"].get<double>(),
                l["wind_y_ms"].get<double>());
    if (l.contains("true_wind_x_ms"))
      std::printf(" %8.2f %8.2f  %8.2f %8.2f", l["true_wind_x_ms"].get<double>(),
                  l["true_wind_y_ms"].get<double>(), l["error_parallel_ms"].get<double>(),
                  l["error_perpendicular_ms"].get<double>());
    else
      std::printf(" %18s %17s", "(not simulated)", "");
    std::printf(" %12.2f\n", l["decay_rate_per_s"].get<double>());
  }
  const auto& step = j["time_step"];
  std::printf("dt for a decay ratio of %.2f on the layers of %.0f%% of the Cn2 or more: %.1f ms "
              "(%d frames)",
              step["threshold"].get<double>(), 100 * step["min_fraction"].get<double>(),
              step["dt_ms"].get<double>(), step["frames"].get<int>());
  if (!j["true_time_step"].is_null())
    std::printf("; from the simulated rates: %.1f ms", j["true_time_step"]["dt_ms"].get<double>());
  std::printf("\n");
  std::printf("past steps at j dt / N: N = %d (a layer moves a node between steps; at most %d)\n",
              step["previous_steps"].get<int>(), step["max_steps"].get<int>());
  if (!j["rms_error_ms"].is_null())
    std::printf("rms error %.2f m/s  (%.0f s)\n", j["rms_error_ms"].get<double>(),
                j["seconds"].get<double>());
  if (unreliable > 0)
    std::printf("warning: %d layer(s) with no delay that moved %g nodes or more inside the "
                "search region (\"reliable\": false): try other --delays-ms\n",
                unreliable, wind::kMinShiftNodes);
  if (const int not_ok = j["frames_not_ok"]; not_ok > 0)
    std::printf("warning: %d frame(s) had a solver status that was not ok\n", not_ok);
  return 0;
}

void add_wind(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<WindCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "wind",
      "estimate each layer's wind from the temporal correlation of the reconstructed layers");
  o->common.add_to(*sub);
  wind::Options& s = o->request.est;
  sub->add_option("--frames", s.frames, "frames correlated (after the burn-in)")
      ->check(CLI::Range(2, 1000000));
  sub->add_option("--burn-in", s.burn_in, "frames reconstructed before the correlation starts")
      ->check(CLI::Range(0, 1000000));
  sub->add_option("--delays-ms", o->request.delays_ms, "correlation delays, ms (comma-separated)")
      ->delimiter(',')
      ->check(positive_number());
  sub->add_option("--iterations", s.iterations, "PCG iterations per frame")
      ->check(count_in(1, kMaxIterations));
  sub->add_option("--threads", s.threads, "OpenMP threads (0: all)")->check(thread_count());
  sub->add_option("--out", o->out, "a FITS file of the correlation maps of every layer");
  sub->add_option("--seed", s.seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", s.sim_oversampling,
                  "WFS phase samples per subaperture side")
      ->check(count_in(1, sim::kMaxSimOversampling));
  sub->add_flag("!--no-noise", s.noise, "noise-free slopes");
  add_boiling_options(*sub, o->request.boiling, o->request.boiling_scale,
                      o->request.boiling_step_ms);
  add_time_step_options(*sub, s.dt_threshold, s.dt_min_fraction, o->request.dt_max_ms,
                        o->request.dt_max_steps);
  sub->callback([o, &exit_code] { exit_code = run_wind(*o); });
}
const bool registered = register_subcommand(&add_wind);

}  // namespace
}  // namespace tomo::cli
