// tomo moao: end-to-end MOAO simulation, the Strehl ratio over the field of the single and the
// multi time-step reconstructors on the same frozen-flow telemetry, and their ratio k_SR
// (tools/moao/moao.hpp; the paper's Section 3).
//
// The field: one direction on axis and, for each radius > 0 of --radii, --azimuths directions
// evenly spaced in angle from --angle0-deg (the paper averages its profiles over six radial
// directions). These replace the configuration's science directions. The multi time-step
// reconstructor uses the configuration's time offsets (change them with
// --set time_offsets.dt_s=[...]); the single one offset 0 only.
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "tools/moao/moao.hpp"
#include "tools/tomo/command.hpp"
#include "tools/wind/wind.hpp"

namespace tomo::cli {
namespace {

struct MoaoCliOptions {
  CommonOptions common;
  moao::Options sim;
  double wavelength_um = 1.65;
  std::string precision = "float";
  std::vector<double> radii_arcsec = {0, 50, 100, 150, 200, 250, 300};
  int azimuths = 6;
  double angle0_deg = 0.0;
  bool wind_from_estimate = false;  // the multi model's winds from tomo wind's estimator
};

std::vector<Direction> field(const MoaoCliOptions& o) {
  std::vector<Direction> d;
  for (double r : o.radii_arcsec) {
    if (r == 0) {
      d.push_back({});
      continue;
    }
    for (int k = 0; k < o.azimuths; ++k) {
      const double a = (o.angle0_deg + 360.0 * k / o.azimuths) * kDeg;
      d.push_back({r * kArcsec * std::cos(a), r * kArcsec * std::sin(a)});
    }
  }
  return d;
}

int run_moao(MoaoCliOptions o) {
  for (std::size_t i = 0; i < o.radii_arcsec.size(); ++i)
    for (std::size_t k = 0; k < i; ++k)
      if (o.radii_arcsec[k] == o.radii_arcsec[i])
        throw ConfigError("--radii", std::to_string(o.radii_arcsec[i]) + " given twice",
                          "distinct radii");
  if (o.radii_arcsec.empty()) throw ConfigError("--radii", "''", "at least one radius");
  // --threads bounds the whole run: the telemetry simulation uses OpenMP's default count.
  if (o.sim.threads > 0) omp_set_num_threads(o.sim.threads);
  const Configuration c = o.common.load_all();
  if (c.geometry.n_offsets() < 2)
    throw ConfigError("time_offsets.dt_s", "no past time offset",
                      "at least one past time offset for the multi time-step reconstructor");
  GeometryConfig model = c.geometry.config();
  model.science = field(o);
  // With --wind-from-estimate, the multi time-step model takes the winds that the wind
  // estimator (tools/wind, its defaults: 800 frames after 200) finds on telemetry of another
  // realisation of the same atmosphere (same profile and winds, seed + 1000), as an RTC
  // would from its earlier frames; the truth keeps the configured winds.
  nlohmann::json model_winds;
  if (o.wind_from_estimate) {
    wind::Options wo;
    wo.threads = o.sim.threads;
    wo.seed = o.sim.seed + 1000;
    wo.noise = o.sim.noise;
    wo.sim_oversampling = o.sim.sim_oversampling;
    GeometryConfig on_axis = c.geometry.config();  // the estimator needs no field directions
    on_axis.science.clear();
    const wind::Result est = wind::estimate_winds(SystemGeometry(on_axis), c.atmosphere, wo);
    model_winds = nlohmann::json::array();
    for (std::size_t l = 0; l < model.layers.size(); ++l) {
      const auto& e = est.layers[l].estimate;
      if (!e.reliable)
        std::fprintf(stderr,
                     "tomo moao: warning: the estimated wind of layer %zu (%g m) is not "
                     "reliable (tomo wind: no delay moved 2 nodes inside the search region)\n",
                     l, model.layers[l].altitude_m);
      model.layers[l].wind_x_ms = e.vx_ms;
      model.layers[l].wind_y_ms = e.vy_ms;
      model_winds.push_back({{"altitude_m", model.layers[l].altitude_m},
                             {"wind_x_ms", e.vx_ms},
                             {"wind_y_ms", e.vy_ms},
                             {"reliable", e.reliable}});
    }
  }
  const SystemGeometry g(model);
  o.sim.wavelength_m = o.wavelength_um * 1e-6;
  o.sim.single_precision = o.precision == "float";
  const moao::Result r = moao::simulate(g, c.atmosphere, o.sim);

  nlohmann::json j;
  j["config"] = g.name();
  j["frames"] = o.sim.frames;
  j["burn_in"] = o.sim.burn_in;
  j["lag_frames"] = o.sim.lag_frames;
  j["wavelength_m"] = o.sim.wavelength_m;
  j["fine_sampling"] = o.sim.fine_sampling;
  j["iterations_per_frame"] = o.sim.iterations;
  j["precision"] = o.precision;
  j["noise"] = o.sim.noise;
  j["seed"] = o.sim.seed;
  j["time_offsets_frames"] = r.multi_offsets_frames;
  std::vector<double> dt;
  for (int f : r.multi_offsets_frames) dt.push_back(f / g.frame_rate_hz());
  j["time_offsets_s"] = dt;
  j["wind_error_ms"] = {{"parallel", o.sim.wind_error_parallel_ms},
                        {"perpendicular", o.sim.wind_error_perpendicular_ms}};
  j["model_winds"] = model_winds;  // null: the configured winds
  // Per radius: the mean over its azimuths (directions of equal radius, to 1e-9 arcsec).
  std::map<long long, std::vector<const moao::DirectionResult*>> by_radius;
  nlohmann::json dirs = nlohmann::json::array();
  double s1 = 0, sm = 0;
  for (const moao::DirectionResult& d : r.directions) {
    const double x = d.direction.x_rad / kArcsec, y = d.direction.y_rad / kArcsec;
    by_radius[std::llround(std::hypot(x, y) * 1e9)].push_back(&d);
    dirs.push_back({{"x_arcsec", x},
                    {"y_arcsec", y},
                    {"strehl_single", d.strehl_single},
                    {"strehl_multi", d.strehl_multi},
                    {"residual_nm_single", d.residual_nm_single},
                    {"residual_nm_multi", d.residual_nm_multi}});
    s1 += d.strehl_single;
    sm += d.strehl_multi;
  }
  nlohmann::json profile = nlohmann::json::array();
  for (const auto& [key, list] : by_radius) {
    double a = 0, b = 0, va = 0, vb = 0;
    for (const moao::DirectionResult* d : list) {
      a += d->strehl_single;
      b += d->strehl_multi;
      va += d->residual_nm_single * d->residual_nm_single;
      vb += d->residual_nm_multi * d->residual_nm_multi;
    }
    const double n = double(list.size());
    profile.push_back({{"radius_arcsec", double(key) / 1e9},
                       {"directions", list.size()},
                       {"strehl_single", a / n},
                       {"strehl_multi", b / n},
                       {"k_sr", a > 0 ? nlohmann::json(b / a) : nlohmann::json()},
                       {"residual_nm_single", std::sqrt(va / n)},
                       {"residual_nm_multi", std::sqrt(vb / n)}});
  }
  const double n = double(r.directions.size());
  // k_SR over the field two ways: the ratio of the mean Strehls over all directions, and the
  // paper's, the mean over the radii of the profile's k_SR.
  double k_sum = 0;
  int k_count = 0;
  for (const auto& p : profile)
    if (!p["k_sr"].is_null()) {
      k_sum += p["k_sr"].get<double>();
      ++k_count;
    }
  const nlohmann::json k_radii = k_count > 0 ? nlohmann::json(k_sum / k_count) : nlohmann::json();
  j["field"] = profile;
  j["mean"] = {{"strehl_single", s1 / n},
               {"strehl_multi", sm / n},
               {"k_sr", s1 > 0 ? nlohmann::json(sm / s1) : nlohmann::json()},
               {"k_sr_over_radii", k_radii}};
  j["frames_not_ok"] = {{"single", r.frames_not_ok_single}, {"multi", r.frames_not_ok_multi}};
  j["directions"] = dirs;
  j["seconds"] = r.seconds;
  if (o.common.json) {
    print_json(j);
    return 0;
  }
  std::printf("%s: MOAO over %d frames (after %d), lag %d frames, Strehl at %.3g um; "
              "multi time-step offsets",
              g.name().c_str(), o.sim.frames, o.sim.burn_in, o.sim.lag_frames, o.wavelength_um);
  for (int f : r.multi_offsets_frames) std::printf(" %d", f);
  std::printf(" frames\n%10s %14s %14s %8s\n", "radius [\"]", "Strehl single", "Strehl multi",
              "k_SR");
  auto k_text = [](const nlohmann::json& k) {
    char text[32] = "n/a";
    if (!k.is_null()) std::snprintf(text, sizeof text, "%.3f", k.get<double>());
    return std::string(text);
  };
  for (const auto& p : profile)
    std::printf("%10.1f %14.4f %14.4f %8s\n", p["radius_arcsec"].get<double>(),
                p["strehl_single"].get<double>(), p["strehl_multi"].get<double>(),
                k_text(p["k_sr"]).c_str());
  std::printf("%10s %14.4f %14.4f %8s   (k_SR averaged over the radii: %s; %.0f s)\n", "field",
              s1 / n, sm / n, k_text(j["mean"]["k_sr"]).c_str(), k_text(k_radii).c_str(),
              r.seconds);
  if (r.frames_not_ok_single + r.frames_not_ok_multi > 0)
    std::printf("warning: frames with a solver status that was not ok: %d single, %d multi\n",
                r.frames_not_ok_single, r.frames_not_ok_multi);
  return 0;
}

void add_moao(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<MoaoCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "moao", "end-to-end MOAO simulation: Strehl over the field, single vs multi time-step");
  o->common.add_to(*sub);
  moao::Options& s = o->sim;
  sub->add_option("--frames", s.frames, "frames evaluated (after the burn-in)")
      ->check(CLI::Range(1, 1000000));
  sub->add_option("--burn-in", s.burn_in, "frames reconstructed before the evaluation")
      ->check(CLI::Range(0, 1000000));
  sub->add_option("--lag-frames", s.lag_frames,
                  "frames between the slopes and the DM shape they give meeting the turbulence")
      ->check(CLI::Range(0, 10000));
  sub->add_option("--wavelength-um", o->wavelength_um, "Strehl wavelength, micrometres")
      ->check(CLI::PositiveNumber);
  sub->add_option("--radii", o->radii_arcsec, "field radii, arcsec (comma-separated)")
      ->delimiter(',')
      ->check(CLI::Range(0.0, 3600.0));
  sub->add_option("--azimuths", o->azimuths, "directions per radius > 0")
      ->check(CLI::Range(1, 360));
  sub->add_option("--angle0-deg", o->angle0_deg, "position angle of the first azimuth, deg")
      ->check(CLI::Range(-360.0, 360.0));
  sub->add_option("--fine-sampling", s.fine_sampling,
                  "residual points per actuator pitch (the DM's fitting error)")
      ->check(CLI::Range(1, 16));
  sub->add_option("--iterations", s.iterations, "PCG iterations per frame")
      ->check(CLI::PositiveNumber);
  sub->add_option("--precision", o->precision, "float or double")
      ->check(CLI::IsMember({"float", "double"}));
  sub->add_option("--threads", s.threads, "OpenMP threads (0: all)")->check(CLI::NonNegativeNumber);
  sub->add_option("--wind-error-parallel", s.wind_error_parallel_ms,
                  "m/s added to every layer's wind speed in the multi time-step model")
      ->check(CLI::Range(-100.0, 100.0));
  sub->add_option("--wind-error-perpendicular", s.wind_error_perpendicular_ms,
                  "m/s added across every layer's wind (90 deg counter-clockwise) in that model")
      ->check(CLI::Range(-100.0, 100.0));
  sub->add_flag("--wind-from-estimate", o->wind_from_estimate,
                "give the multi time-step model the winds estimated by tomo wind's method (on "
                "another realisation of the same atmosphere) instead of the configured ones");
  sub->add_option("--seed", s.seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", s.sim_oversampling,
                  "WFS phase samples per subaperture side")
      ->check(CLI::PositiveNumber);
  sub->add_flag("!--no-noise", s.noise, "noise-free slopes");
  sub->callback([o, &exit_code] { exit_code = run_moao(*o); });
}
const bool registered = register_subcommand(&add_moao);

}  // namespace
}  // namespace tomo::cli
