// tomo slodar: the turbulence profile (relative Cn2 per altitude, and r0) from the spatial
// cross-covariances of the slopes of pairs of WFS (estimation/slodar.hpp; Butterley et al.
// 2006) on simulated frozen-flow telemetry, on the fit's altitudes and mapped onto the
// configuration's reconstruction layers, against the simulated profile.
#include <omp.h>

#include <cstdio>
#include <string>

#include "tools/summaries/summaries.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"

namespace tomo::cli {
namespace {

struct SlodarCliOptions {
  CommonOptions common;
  summary::SlodarRequest request;
  std::vector<double> altitudes_km;
  double max_altitude_km = slodar::kDefaultMaxAltitudeM / 1e3;
  int threads = 0;
};

int run_slodar(const SlodarCliOptions& o) {
  if (o.threads > 0) omp_set_num_threads(o.threads);  // the telemetry simulation's
  auto request = o.request;
  for (double km : o.altitudes_km) request.fit.altitudes_m.push_back(km * 1e3);
  request.fit.max_altitude_m = o.max_altitude_km * 1e3;
  Progress progress("tomo slodar: frames", 0, o.common.quiet);
  request.sim.progress = [&progress](int done, int total) { progress.update(done, total); };
  const Configuration c = o.common.load_all();
  const nlohmann::json j = summary::slodar(c, request);
  progress.finish();
  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: SLODAR profile from %ld frames (%d realisation(s) of %.1f s)\n",
              j["config"].get<std::string>().c_str(), j["frames"].get<long>(),
              j["realisations"].get<int>(), j["seconds_simulated"].get<double>());
  int used = 0, cross = 0;
  for (const auto& p : j["pairs"]) {
    used += p["used"].get<bool>() ? 1 : 0;
    cross += p["used"].get<bool>() && p.contains("resolution_m") ? 1 : 0;
  }
  std::printf("pairs used: %d (%d of two WFS)\n", used, cross);
  std::printf("%12s %12s\n", "altitude [m]", "fraction");
  for (const auto& a : j["altitudes"])
    if (a["cn2_fraction"].get<double>() > 5e-4)
      std::printf("%12.0f %12.3f\n", a["altitude_m"].get<double>(),
                  a["cn2_fraction"].get<double>());
  std::printf("on the reconstruction layers:\n%12s %12s %12s\n", "altitude [m]", "estimated",
              "true");
  for (const auto& l : j["layers"])
    std::printf("%12.0f %12.3f %12.3f\n", l["altitude_m"].get<double>(),
                l["cn2_fraction"].get<double>(), l["true_cn2_fraction"].get<double>());
  if (j.contains("winds")) {
    std::printf("winds from the slopes' temporal cross-covariances:\n%12s %18s %18s %8s %8s\n",
                "altitude [m]", "estimated [m/s]", "true [m/s]", "e_par", "e_perp");
    for (const auto& w : j["winds"]) {
      std::printf("%12.0f %8.2f %8.2f  ", w["altitude_m"].get<double>(),
                  w["wind_x_ms"].get<double>(), w["wind_y_ms"].get<double>());
      if (w.contains("true_wind_x_ms"))
        std::printf("%8.2f %8.2f  %8.2f %8.2f%s\n", w["true_wind_x_ms"].get<double>(),
                    w["true_wind_y_ms"].get<double>(), w["error_parallel_ms"].get<double>(),
                    w["error_perpendicular_ms"].get<double>(),
                    w["reliable"].get<bool>() ? "" : "  (unreliable)");
      else
        std::printf("%18s\n", "(not simulated)");
    }
  }
  std::printf("r0 %.4f m (true %.4f m, %+.1f%%); largest fraction error %.3f; fit residual "
              "%.3f  (%.0f s)\n",
              j["r0_m"].get<double>(), j["true_r0_m"].get<double>(),
              100 * j["r0_error"].get<double>(), j["max_fraction_error"].get<double>(),
              j["relative_residual"].get<double>(), j["seconds"].get<double>());
  return 0;
}

void add_slodar(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<SlodarCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "slodar", "estimate the turbulence profile from the cross-covariances of the WFS slopes");
  o->common.add_to(*sub);
  slodar::SimOptions& s = o->request.sim;
  slodar::Options& f = o->request.fit;
  sub->add_option("--frames", s.frames, "frames averaged, per realisation")
      ->check(CLI::Range(2, 100000000));
  sub->add_option("--realisations", s.realisations,
                  "independent atmospheres whose frames are averaged together")
      ->check(CLI::Range(1, 10000));
  sub->add_option("--altitudes-km", o->altitudes_km,
                  "the fit's altitudes, km, ascending (comma-separated; default: the pairs' "
                  "resolution up to --max-altitude-km)")
      ->delimiter(',');
  sub->add_option("--max-altitude-km", o->max_altitude_km, "the automatic altitudes' top, km")
      ->check(positive_number());
  sub->add_option("--band", f.band_subapertures,
                  "offsets this many subapertures from a baseline's line enter the fit")
      ->check(CLI::Range(0.0, 1000.0));
  sub->add_option("--delays-ms", o->request.delays_ms,
                  "also each layer's wind from the slopes' temporal cross-covariances at these "
                  "delays, ms (comma-separated, ascending)")
      ->delimiter(',')
      ->check(positive_number());
  sub->add_flag("!--no-auto", f.auto_covariances,
                "fit the cross-covariances of distinct WFS only (not each WFS with itself)");
  sub->add_option("--threads", o->threads, "OpenMP threads (0: all)")->check(thread_count());
  sub->add_option("--seed", s.seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", s.sim_oversampling,
                  "WFS phase samples per subaperture side")
      ->check(count_in(1, sim::kMaxSimOversampling));
  sub->add_flag("!--no-noise", s.noise, "noise-free slopes");
  sub->callback([o, &exit_code] { exit_code = run_slodar(*o); });
}
const bool registered = register_subcommand(&add_slodar);

}  // namespace
}  // namespace tomo::cli
