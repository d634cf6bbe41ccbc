// tomo info: the geometry of a configuration (grids, unknowns, slopes, memory), and with
// --time the cost of one application of the normal operator.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>

#include "operators/normal_operator.hpp"
#include "preconditioners/fourier.hpp"
#include "tools/tomo/command.hpp"

namespace tomo::cli {

namespace {

// Where a WFS's valid subapertures come from: its map, the threshold on its pupil amplitude
// map, or the threshold on the telescope pupil.
std::string valid_from(const Wfs& w) {
  return !w.valid_map.empty() ? "map" : !w.amplitude.empty() ? "amplitude" : "threshold";
}

struct InfoOptions {
  CommonOptions common;
  bool time = false;
  bool maps = false;  // print the valid-subaperture maps
  int threads = 0;
  int repeats = 20;
};

template <class T>
double time_normal_ms(const SystemGeometry& g, int threads, int repeats) {
  NormalOperator<T> a(g, threads);
  Vec<T> x = Vec<T>::Random(a.cols());
  Vec<T> y(a.rows());
  a.apply(x, y);  // warm-up
  std::vector<double> ms;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    a.apply(x, y);
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

double arcsec(double rad) { return rad / kArcsec; }

int run_info(const InfoOptions& o) {
  const SystemGeometry g = o.common.load();
  nlohmann::json j;
  j["name"] = g.name();
  j["n_unknowns"] = g.n_unknowns();
  j["n_slopes"] = g.n_slopes();
  j["n_slopes_stacked"] = g.n_slopes() * g.n_offsets();
  j["time_offsets_frames"] = g.offsets_frames();
  j["frame_rate_hz"] = g.frame_rate_hz();
  j["oversampling"] = g.oversampling();
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    j["layers"].push_back({{"altitude_m", g.layers()[l].altitude_m},
                           {"cn2_fraction", g.layers()[l].cn2_fraction},
                           {"wind_ms", {g.layers()[l].wind_x_ms, g.layers()[l].wind_y_ms}},
                           {"nx", grid.nx},
                           {"ny", grid.ny},
                           {"dx_m", grid.dx},
                           {"origin_m", {grid.x0, grid.y0}},
                           {"n_unknowns", grid.size()}});
  }
  for (const Wfs& w : g.wfs()) {
    nlohmann::json rows = nlohmann::json::array();  // row 0 at the lowest y, x along the row
    for (int r = 0; r < w.n_subap; ++r) {
      std::string row;
      for (int i = 0; i < w.n_subap; ++i)
        row += w.valid[std::size_t(r) * w.n_subap + i] ? '1' : '0';
      rows.push_back(row);
    }
    nlohmann::json amplitude = nullptr;
    if (!w.amplitude.empty())
      amplitude = {{"side_pixels", w.amplitude_side},
                   {"pixels_per_subaperture", w.amplitude_side / w.n_subap}};
    j["wfs"].push_back(
        {{"n_subapertures", w.n_subap},
         {"valid_map", rows},
         {"valid_from", valid_from(w)},
         {"pupil_amplitude", amplitude},
         {"slope_order", to_string(w.slope_order.value_or(SlopeOrder::kXxyy))},
         {"pitch_m", w.pitch_m},
         {"n_valid_subapertures", w.n_valid()},
         {"direction_arcsec", {arcsec(w.star.direction.x_rad), arcsec(w.star.direction.y_rad)}},
         {"range_m", w.star.is_lgs() ? nlohmann::json(w.star.range_m) : nlohmann::json(nullptr)},
         {"sigma_rad", w.noise.sigma_rad}});
  }
  for (const Direction& d : g.science())
    j["science_arcsec"].push_back({arcsec(d.x_rad), arcsec(d.y_rad)});
  const auto [fft_nx, fft_ny] = fourier_grid(g);
  j["fourier_grid"] = {fft_nx, fft_ny};
  j["memory_bytes"] = {{"double", solver_memory_bytes(g, sizeof(double))},
                       {"float", solver_memory_bytes(g, sizeof(float))}};
  if (o.time) {
    j["normal_operator_ms"] = {{"double", time_normal_ms<double>(g, o.threads, o.repeats)},
                               {"float", time_normal_ms<float>(g, o.threads, o.repeats)}};
    j["threads"] = o.threads > 0 ? o.threads : ForwardModel<float>(g, 0).threads();
  }

  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: %.1f m telescope (obstruction %.2f m), %.0f Hz, oversampling %d\n",
              g.name().c_str(), g.telescope().diameter_m, g.telescope().obstruction_m,
              g.frame_rate_hz(), g.oversampling());
  std::printf("\nlayer  altitude [m]  fraction  wind [m/s]      grid       dx [m]  unknowns\n");
  for (int l = 0; l < g.n_layers(); ++l) {
    const Grid& grid = g.grids()[l];
    std::printf("%5d  %12.0f  %8.4f  (%5.1f, %5.1f)  %4d x %-4d  %6.3f  %8td\n", l,
                g.layers()[l].altitude_m, g.layers()[l].cn2_fraction, g.layers()[l].wind_x_ms,
                g.layers()[l].wind_y_ms, grid.nx, grid.ny, grid.dx, grid.size());
  }
  std::printf("\nwfs  guide star          direction [arcsec]  subaps  valid  sigma [mas]\n");
  for (int w = 0; w < g.n_wfs(); ++w) {
    const Wfs& s = g.wfs()[w];
    char star[32];
    if (s.star.is_lgs())
      std::snprintf(star, sizeof star, "LGS %.0f km", s.star.range_m / 1e3);
    else
      std::snprintf(star, sizeof star, "NGS");
    std::printf("%3d  %-18s  (%7.1f, %7.1f)  %3dx%-3d %5d  %11.2f\n", w, star,
                arcsec(s.star.direction.x_rad), arcsec(s.star.direction.y_rad), s.n_subap,
                s.n_subap, s.n_valid(), arcsec(s.noise.sigma_rad) * 1e3);
  }
  for (int w = 0; w < g.n_wfs(); ++w) {
    const Wfs& s = g.wfs()[w];
    const std::string from = valid_from(s);
    std::printf("wfs %d: valid subapertures from %s, %s, slope order in files %s%s\n", w,
                from == "map"         ? "the configured map"
                : from == "amplitude" ? "the threshold on the pupil amplitude map"
                                      : "the illuminated-fraction threshold",
                s.amplitude.empty()
                    ? "uniform gradient weights"
                    : ("gradient weights from the pupil amplitude map (" +
                       std::to_string(s.amplitude_side / s.n_subap) + " px per subaperture)")
                          .c_str(),
                to_string(s.slope_order.value_or(SlopeOrder::kXxyy)), o.maps ? ":" : "");
    if (o.maps)  // the top row first, as the pupil is seen
      for (int r = s.n_subap - 1; r >= 0; --r) {
        std::string row;
        for (int i = 0; i < s.n_subap; ++i)
          row += s.valid[std::size_t(r) * s.n_subap + i] ? '#' : '.';
        std::printf("    %s\n", row.c_str());
      }
  }
  std::printf("\ntime offsets [frames]:");
  for (int f : g.offsets_frames()) std::printf(" %d", f);
  std::printf("\nunknowns: %td   slopes per frame: %td   stacked slopes: %td\n", g.n_unknowns(),
              g.n_slopes(), g.n_slopes() * g.n_offsets());
  std::printf("FD preconditioner grid: %d x %d (the layers zero-padded to it)\n", fft_nx, fft_ny);
  std::printf("solver memory: %.1f MiB (double), %.1f MiB (float)\n",
              static_cast<double>(solver_memory_bytes(g, 8)) / 1048576.0,
              static_cast<double>(solver_memory_bytes(g, 4)) / 1048576.0);
  if (o.time) {
    std::printf("normal operator A x, %d thread(s), median of %d: %.3f ms (double), %.3f ms "
                "(float)\n",
                j["threads"].get<int>(), o.repeats, j["normal_operator_ms"]["double"].get<double>(),
                j["normal_operator_ms"]["float"].get<double>());
  }
  return 0;
}

}  // namespace

namespace {
void add_info(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<InfoOptions>();
  CLI::App* sub = app.add_subcommand("info", "print the geometry of a configuration");
  opts->common.add_to(*sub);
  sub->add_flag("--time", opts->time, "time one application of the normal operator");
  sub->add_flag("--maps", opts->maps,
                "print each WFS's valid subapertures (# valid, top row first)");
  sub->add_option("--threads", opts->threads, "OpenMP threads (0: all)")->check(thread_count());
  sub->add_option("--repeats", opts->repeats, "timed applications")->check(count_in(1, 1'000'000));
  sub->callback([opts, &exit_code] { exit_code = run_info(*opts); });
}
const bool registered = register_subcommand(&add_info);
}  // namespace

}  // namespace tomo::cli
