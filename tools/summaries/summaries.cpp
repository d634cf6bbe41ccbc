#include "tools/summaries/summaries.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <numeric>

#include "tools/analytic/analytic.hpp"

namespace tomo::summary {
namespace {

double nm(double m2) { return std::sqrt(m2) * 1e9; }

// The simulated atmosphere's boiling from the request's keys (ConfigError naming the key).
sim::Boiling boiling_of(const std::string& model, double scale, double step_ms) {
  if (!(step_ms > 0 && step_ms <= 1000))
    throw ConfigError("boiling_step_ms (--boiling-step-ms)", format_number(step_ms),
                      "a keyframe step > 0 and at most 1000 ms");
  if (!(scale > 0 && std::isfinite(scale)))
    throw ConfigError("boiling_scale (--boiling-scale)", format_number(scale),
                      "a factor > 0 on the paper's rate");
  sim::Boiling b;
  try {
    b = sim::parse_boiling(model, scale, step_ms * 1e-3);
  } catch (const std::invalid_argument&) {
    throw ConfigError("boiling (--boiling)", "'" + model + "'",
                      "frozen, paper, or an e-folding time in seconds (> 0)");
  }
  if (scale != 1.0 && b.model != sim::Boiling::Model::kPaper)
    throw ConfigError("boiling_scale (--boiling-scale)",
                      format_number(scale) + " with --boiling " + model,
                      "a scale only with --boiling paper (the factor on its rate)");
  return b;
}

// choose_time_step's rule from the request's keys (ConfigError naming the key).
void check_time_step_keys(double threshold, double min_fraction, double max_ms) {
  if (!(threshold > 0 && threshold < 1))
    throw ConfigError("dt_threshold (--dt-threshold)", format_number(threshold),
                      "a decay ratio between 0 and 1");
  if (!(min_fraction >= 0 && min_fraction <= 1))
    throw ConfigError("dt_min_fraction (--dt-min-fraction)", format_number(min_fraction),
                      "a Cn2 fraction from 0 to 1");
  if (!(max_ms > 0 && max_ms <= 10000))
    throw ConfigError("dt_max_ms (--dt-max-ms)", format_number(max_ms),
                      "a longest dt > 0 and at most 10,000 ms");
}

// choose_previous_steps's cap (0: the configuration's number of past offsets).
void check_max_steps_key(int max_steps) {
  if (max_steps < 0 || max_steps > 16)
    throw ConfigError("dt_max_steps (--dt-max-steps)", std::to_string(max_steps),
                      "0 (the configuration's number of past steps) to 16");
}

nlohmann::json boiling_json(const sim::Boiling& b) {
  nlohmann::json j = {{"model", sim::to_string(b.model)}};
  if (b.model == sim::Boiling::Model::kFrozen) return j;
  if (b.model == sim::Boiling::Model::kPaper) j["scale"] = b.scale;
  if (b.model == sim::Boiling::Model::kTime) j["time_s"] = b.time_s;
  j["step_s"] = b.step_s;
  return j;
}

// Estimated winds against the simulated ones: each entry's true wind and its error along and
// across it, and the rms of the errors' lengths over the entries with a truth (null: none).
struct WindTruth {
  double e2 = 0;
  int n = 0;
  void add(nlohmann::json& entry, double x, double y, double true_x, double true_y) {
    const wind::WindError err = wind::wind_error(x, y, true_x, true_y);
    entry["true_wind_x_ms"] = true_x;
    entry["true_wind_y_ms"] = true_y;
    entry["error_parallel_ms"] = err.parallel_ms;
    entry["error_perpendicular_ms"] = err.perpendicular_ms;
    e2 += err.parallel_ms * err.parallel_ms + err.perpendicular_ms * err.perpendicular_ms;
    ++n;
  }
  [[nodiscard]] nlohmann::json rms() const {
    return n > 0 ? nlohmann::json(std::sqrt(e2 / n)) : nlohmann::json();
  }
};

nlohmann::json errors_json(const TomographicError& e, const nlohmann::json& directions) {
  nlohmann::json j;
  j["directions_arcsec"] = directions;
  for (std::size_t k = 0; k < e.geo_m2.size(); ++k) {
    j["sigma_tomo_nm"].push_back(nm(e.tomo_m2(k)));
    j["sigma_geo_nm"].push_back(nm(e.geo_m2[k]));
    j["sigma_noise_nm"].push_back(nm(e.noise_m2[k]));
  }
  return j;
}

std::vector<Direction> field(const MoaoRequest& o) {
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

std::string number(double v) { return format_number(v); }

}  // namespace

nlohmann::json analytic(const SystemGeometry& g, const AnalyticRequest& request) {
  const std::string& reg = request.regulariser;
  if (reg != "laplacian" && reg != "exact" && reg != "both")
    throw ConfigError("regulariser (--regulariser)", "'" + reg + "'", "laplacian, exact or both");
  check_threads(request.threads, "threads (--threads)");
  AnalyticOptions opts;
  opts.laplacian = reg != "exact";
  opts.exact = reg != "laplacian";
  opts.threads = request.threads;
  opts.progress = request.progress;
  const AnalyticResult r = analytic_error(g, opts);

  nlohmann::json dirs = nlohmann::json::array();
  for (const Direction& d : r.directions) dirs.push_back({d.x_rad / kArcsec, d.y_rad / kArcsec});
  nlohmann::json j;
  j["name"] = g.name();
  j["n_unknowns"] = r.n_unknowns;
  j["n_slopes_single"] = r.n_slopes_single;
  j["n_slopes_multi"] = r.n_slopes_multi;
  j["n_aperture_nodes"] = r.n_nodes;
  j["time_offsets_frames"] = g.offsets_frames();
  std::vector<double> offsets_s;
  for (int k = 0; k < g.n_offsets(); ++k) offsets_s.push_back(g.offset_s(k));
  j["time_offsets_s"] = offsets_s;
  for (const Wfs& w : g.wfs()) j["noise_sigma_rad"].push_back(w.noise.sigma_rad);
  j["directions_arcsec"] = dirs;
  for (double u : r.uncorrected_m2) j["sigma_uncorrected_nm"].push_back(nm(u));
  j["regulariser"] = opts.laplacian ? "laplacian" : "exact";
  const TomographicError& top_single = opts.laplacian ? *r.laplacian_single : *r.exact_single;
  const TomographicError& top_multi = opts.laplacian ? *r.laplacian_multi : *r.exact_multi;
  j["single"] = errors_json(top_single, dirs);
  j["multi"] = errors_json(top_multi, dirs);
  if (opts.exact) {
    j["exact_prior"]["single"] = errors_json(*r.exact_single, dirs);
    j["exact_prior"]["multi"] = errors_json(*r.exact_multi, dirs);
  }
  j["memory_bytes"] = r.memory_bytes;
  j["seconds"] = r.seconds;
  return j;
}

nlohmann::json moao(const Configuration& c, MoaoRequest o, moao::Result* raw) {
  if (o.radii_arcsec.empty())
    throw ConfigError("radii_arcsec (--radii)", "''", "at least one radius");
  for (std::size_t i = 0; i < o.radii_arcsec.size(); ++i) {
    const double r = o.radii_arcsec[i];
    if (!(r >= 0 && r <= 3600))
      throw ConfigError("radii_arcsec (--radii)", number(r), "radii of 0 to 3600 arcsec");
    for (std::size_t k = 0; k < i; ++k)
      if (o.radii_arcsec[k] == r)
        throw ConfigError("radii_arcsec (--radii)", format_number(r) + " given twice",
                          "distinct radii");
  }
  if (o.azimuths < 1 || o.azimuths > 360)
    throw ConfigError("azimuths (--azimuths)", std::to_string(o.azimuths), "1 to 360");
  if (!(std::abs(o.angle0_deg) <= 360))
    throw ConfigError("angle0_deg (--angle0-deg)", number(o.angle0_deg), "-360 to 360");
  if (!(o.wavelength_um > 0 && std::isfinite(o.wavelength_um)))
    throw ConfigError("wavelength_um (--wavelength-um)", number(o.wavelength_um),
                      "a positive wavelength");
  if (o.precision != "float" && o.precision != "double")
    throw ConfigError("precision (--precision)", "'" + o.precision + "'", "float or double");
  check_threads(o.sim.threads, "threads (--threads)");
  if (!(o.strehl_box_arcsec == 0 || (o.strehl_box_arcsec >= 1e-3 && o.strehl_box_arcsec <= 100)))
    throw ConfigError("strehl_box_arcsec (--strehl-box-arcsec)", number(o.strehl_box_arcsec),
                      "0 (none) or a box of 1e-3 to 100 arcsec");
  if (!(o.ee_box_arcsec == 0 || (o.ee_box_arcsec >= 1e-3 && o.ee_box_arcsec <= 100)))
    throw ConfigError("ee_box_arcsec (--ee-box-arcsec)", number(o.ee_box_arcsec),
                      "0 (none) or a box of 1e-3 to 100 arcsec");
  if (c.geometry.n_offsets() < 2)
    throw ConfigError("time_offsets.dt_s", "no past time offset",
                      "at least one past time offset for the multi time-step reconstructor");
  GeometryConfig model = c.geometry.config();
  model.science = field(o);
  // With wind_from_estimate, the multi time-step model takes the winds that the wind
  // estimator (tools/wind, its defaults: 800 frames after 200) finds on telemetry of another
  // realisation of the same atmosphere (same profile and winds, seed + 1000), as an RTC
  // would from its earlier frames; the truth keeps the configured winds.
  o.sim.boiling = boiling_of(o.boiling, o.boiling_scale, o.boiling_step_ms);
  check_time_step_keys(o.dt_threshold, o.dt_min_fraction, o.dt_max_ms);
  check_max_steps_key(o.dt_max_steps);
  nlohmann::json model_winds, time_step;
  wind::Result est;
  if (o.wind_from_estimate || o.dt_from_estimate) {
    wind::Options wo;
    wo.threads = o.sim.threads;
    wo.seed = o.sim.seed + 1000;
    wo.noise = o.sim.noise;
    wo.sim_oversampling = o.sim.sim_oversampling;
    wo.boiling = o.sim.boiling;
    wo.dt_threshold = o.dt_threshold;
    wo.dt_min_fraction = o.dt_min_fraction;
    wo.dt_max_s = o.dt_max_ms * 1e-3;
    wo.dt_max_steps = o.dt_max_steps;
    GeometryConfig on_axis = c.geometry.config();  // the estimator needs no field directions
    on_axis.science.clear();
    est = wind::estimate_winds(SystemGeometry(on_axis), c.atmosphere, wo);
    if (o.dt_from_estimate) {
      // N past offsets at j dt / N, distinct whole frames (N <= dt's frames).
      const int n = est.previous_steps.steps;
      const int frames = est.time_step.frames;
      model.offsets_frames = {0};
      for (int k = 1; k <= n; ++k)
        model.offsets_frames.push_back(int(std::lround(double(k) * frames / n)));
      std::vector<double> rates;
      for (const wind::LayerWind& w : est.layers) rates.push_back(w.estimate.decay_rate_per_s);
      time_step = {{"dt_ms", frames / c.geometry.frame_rate_hz() * 1e3},
                   {"frames", frames},
                   {"limiting_layer", est.time_step.limiting_layer},
                   {"previous_steps", n},
                   {"fastest_layer", est.previous_steps.fastest_layer},
                   {"max_steps", est.max_steps},
                   {"decay_rate_per_s", rates},
                   {"threshold", o.dt_threshold},
                   {"min_fraction", o.dt_min_fraction},
                   {"max_ms", o.dt_max_ms}};
    }
  }
  if (o.wind_from_estimate) {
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
  if (o.sim.online) {
    if (o.online_delays_ms.empty())
      throw ConfigError("online_delays_ms (--online-delays-ms)", "''", "at least one delay");
    o.sim.online_estimator.delays_s.clear();
    for (double ms : o.online_delays_ms) {
      if (!(ms > 0 && ms <= 1e5))
        throw ConfigError("online_delays_ms (--online-delays-ms)", format_number(ms),
                          "delays > 0 and at most 100 s");
      o.sim.online_estimator.delays_s.push_back(ms * 1e-3);
    }
  }
  o.sim.wavelength_m = o.wavelength_um * 1e-6;
  o.sim.single_precision = o.precision == "float";
  o.sim.strehl_box_rad = o.strehl_box_arcsec * kArcsec;
  o.sim.ee_box_rad = o.ee_box_arcsec * kArcsec;
  const moao::Result r = moao::simulate(g, c.atmosphere, o.sim);
  const bool box = r.strehl_box_rad > 0, ee = r.ee_box_rad > 0;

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
  j["noise_draw"] = sim::to_string(o.sim.noise_draw);
  j["seed"] = o.sim.seed;
  j["time_offsets_frames"] = r.multi_offsets_frames;
  std::vector<double> dt;
  for (int f : r.multi_offsets_frames) dt.push_back(f / g.frame_rate_hz());
  j["time_offsets_s"] = dt;
  j["wind_error_ms"] = {{"parallel", o.sim.wind_error_parallel_ms},
                        {"perpendicular", o.sim.wind_error_perpendicular_ms}};
  j["model_winds"] = model_winds;  // null: the configured winds
  j["time_step"] = time_step;      // null: the configured offsets
  j["boiling"] = boiling_json(o.sim.boiling);
  if (box) j["strehl_box_arcsec"] = r.strehl_box_rad / kArcsec;  // as clipped to the PSF
  if (ee) j["ee_box_arcsec"] = r.ee_box_rad / kArcsec;
  // Per radius: the mean over its azimuths (directions of equal radius, to 1e-9 arcsec).
  std::map<long long, std::vector<const moao::DirectionResult*>> by_radius;
  nlohmann::json dirs = nlohmann::json::array();
  double s1 = 0, sm = 0, so = 0, b1 = 0, bm = 0;
  for (const moao::DirectionResult& d : r.directions) {
    const double x = d.direction.x_rad / kArcsec, y = d.direction.y_rad / kArcsec;
    by_radius[std::llround(std::hypot(x, y) * 1e9)].push_back(&d);
    dirs.push_back({{"x_arcsec", x},
                    {"y_arcsec", y},
                    {"strehl_single", d.strehl_single},
                    {"strehl_multi", d.strehl_multi},
                    {"residual_nm_single", d.residual_nm_single},
                    {"residual_nm_multi", d.residual_nm_multi}});
    if (o.sim.online) {
      dirs.back()["strehl_online"] = d.strehl_online;
      dirs.back()["residual_nm_online"] = d.residual_nm_online;
    }
    if (box) {
      dirs.back()["strehl_box_single"] = d.strehl_box_single;
      dirs.back()["strehl_box_multi"] = d.strehl_box_multi;
    }
    if (ee) {
      dirs.back()["ee_single"] = d.ee_single;
      dirs.back()["ee_multi"] = d.ee_multi;
    }
    s1 += d.strehl_single;
    sm += d.strehl_multi;
    so += d.strehl_online;
    b1 += d.strehl_box_single;
    bm += d.strehl_box_multi;
  }
  nlohmann::json profile = nlohmann::json::array();
  for (const auto& [key, list] : by_radius) {
    double a = 0, b = 0, va = 0, vb = 0, ba = 0, bb = 0, on_s = 0, on_v = 0;
    for (const moao::DirectionResult* d : list) {
      a += d->strehl_single;
      b += d->strehl_multi;
      on_s += d->strehl_online;
      on_v += d->residual_nm_online * d->residual_nm_online;
      va += d->residual_nm_single * d->residual_nm_single;
      vb += d->residual_nm_multi * d->residual_nm_multi;
      ba += d->strehl_box_single;
      bb += d->strehl_box_multi;
    }
    const double n = double(list.size());
    profile.push_back({{"radius_arcsec", double(key) / 1e9},
                       {"directions", list.size()},
                       {"strehl_single", a / n},
                       {"strehl_multi", b / n},
                       {"k_sr", a > 0 ? nlohmann::json(b / a) : nlohmann::json()},
                       {"residual_nm_single", std::sqrt(va / n)},
                       {"residual_nm_multi", std::sqrt(vb / n)}});
    if (o.sim.online) {
      profile.back()["strehl_online"] = on_s / n;
      profile.back()["k_sr_online"] = a > 0 ? nlohmann::json(on_s / a) : nlohmann::json();
      profile.back()["residual_nm_online"] = std::sqrt(on_v / n);
    }
    if (box) {
      profile.back()["strehl_box_single"] = ba / n;
      profile.back()["strehl_box_multi"] = bb / n;
      profile.back()["k_sr_box"] = ba > 0 ? nlohmann::json(bb / ba) : nlohmann::json();
    }
  }
  const double n = double(r.directions.size());
  // k_SR over the field two ways: the ratio of the mean Strehls over all directions, and the
  // paper's, the mean over the radii of the profile's k_SR (key: "k_sr" or "k_sr_online").
  auto over_radii = [&profile](const char* key) {
    double sum = 0;
    int count = 0;
    for (const auto& p : profile)
      if (!p[key].is_null()) {
        sum += p[key].get<double>();
        ++count;
      }
    return count > 0 ? nlohmann::json(sum / count) : nlohmann::json();
  };
  j["field"] = profile;
  j["mean"] = {{"strehl_single", s1 / n},
               {"strehl_multi", sm / n},
               {"k_sr", s1 > 0 ? nlohmann::json(sm / s1) : nlohmann::json()},
               {"k_sr_over_radii", over_radii("k_sr")}};
  if (o.sim.online) {
    j["mean"]["strehl_online"] = so / n;
    j["mean"]["k_sr_online"] = s1 > 0 ? nlohmann::json(so / s1) : nlohmann::json();
    j["mean"]["k_sr_online_over_radii"] = over_radii("k_sr_online");
    const moao::OnlineResult& on = r.online;
    nlohmann::json winds = nlohmann::json::array();
    WindTruth truth;
    for (std::size_t l = 0; l < on.wind_x_ms.size(); ++l) {
      nlohmann::json w = {{"altitude_m", g.layers()[l].altitude_m},
                          {"wind_x_ms", on.wind_x_ms[l]},
                          {"wind_y_ms", on.wind_y_ms[l]},
                          {"reliable", l < on.reliable.size() && on.reliable[l]}};
      for (const Layer& a : c.atmosphere.layers)
        if (std::abs(a.altitude_m - g.layers()[l].altitude_m) < 1e-6)
          truth.add(w, on.wind_x_ms[l], on.wind_y_ms[l], a.wind_x_ms, a.wind_y_ms);
      winds.push_back(w);
    }
    j["online"] = {{"windows", on.windows},
                   {"applied", on.applied},
                   {"profiles", on.profiles},
                   {"dropped_frames", on.dropped},
                   {"window_end_frames", on.window_end_frames},
                   {"window_s", o.sim.online_estimator.window_s},
                   {"delays_s", o.sim.online_estimator.delays_s},
                   {"winds", winds},
                   {"rms_wind_error_ms", truth.rms()},
                   {"cn2_fraction", on.cn2_fraction},
                   {"error", on.error},
                   {"frames_not_ok", on.frames_not_ok}};
  }
  if (box) {
    j["mean"]["strehl_box_single"] = b1 / n;
    j["mean"]["strehl_box_multi"] = bm / n;
  }
  if (o.sim.check()) {
    // The check pair against the main one, per radius and over the field, as above.
    const int check_burn_in = o.sim.check_burn_in >= 0 ? o.sim.check_burn_in : o.sim.burn_in;
    const int check_iterations =
        o.sim.check_iterations > 0 ? o.sim.check_iterations : o.sim.iterations;
    nlohmann::json field = nlohmann::json::array();
    double kc = 0, km = 0;
    int radii = 0;
    std::size_t i = 0;
    for (const auto& [key, list] : by_radius) {
      double a = 0, b = 0;
      for (const moao::DirectionResult* d : list) {
        a += d->strehl_check_single;
        b += d->strehl_check_multi;
      }
      const nlohmann::json& main = profile[i++];
      const double n_r = double(list.size());
      field.push_back({{"radius_arcsec", double(key) / 1e9},
                       {"strehl_single", a / n_r},
                       {"strehl_multi", b / n_r},
                       {"k_sr", a > 0 ? nlohmann::json(b / a) : nlohmann::json()}});
      if (a > 0 && !main["k_sr"].is_null()) {
        kc += b / a;
        km += main["k_sr"].get<double>();
        ++radii;
      }
    }
    double t1 = 0, tm = 0;
    for (const moao::DirectionResult& d : r.directions) {
      t1 += d.strehl_check_single;
      tm += d.strehl_check_multi;
    }
    j["check"] = {
        {"burn_in", check_burn_in},
        {"iterations_per_frame", check_iterations},
        {"field", field},
        {"mean",
         {{"strehl_single", t1 / n},
          {"strehl_multi", tm / n},
          {"k_sr", t1 > 0 ? nlohmann::json(tm / t1) : nlohmann::json()},
          {"k_sr_over_radii", radii > 0 ? nlohmann::json(kc / radii) : nlohmann::json()}}},
        // The main pair's k_SR over the radii over the check pair's, minus 1.
        {"k_sr_over_radii_change",
         radii > 0 && kc > 0 ? nlohmann::json(km / kc - 1.0) : nlohmann::json()},
        {"frames_not_ok", r.frames_not_ok_check}};
  }
  j["frames_not_ok"] = {{"single", r.frames_not_ok_single}, {"multi", r.frames_not_ok_multi}};
  j["directions"] = dirs;
  j["seconds"] = r.seconds;
  if (raw != nullptr) *raw = r;
  return j;
}

nlohmann::json wind(const Configuration& c, WindRequest o, wind::Result* raw) {
  const SystemGeometry& g = c.geometry;
  check_threads(o.est.threads, "threads (--threads)");
  wind::check_counts(o.est);  // before the delays, which are checked against the frames
  // The delays, as whole frames (what the estimator uses), ascending and distinct.
  o.est.delays_s.clear();
  std::vector<long> frames_used;
  for (double ms : o.delays_ms) {
    const double f = ms * 1e-3 * g.frame_rate_hz();
    const std::string value = format_number(ms) + " ms (" + format_number(f) + " frames at " +
                              format_number(g.frame_rate_hz()) + " Hz)";
    if (!std::isfinite(f) || f < 0.5 || f >= o.est.frames - 0.5)
      throw ConfigError("delays_ms (--delays-ms)", value,
                        "delays that round to 1 to --frames - 1 whole frames");
    const long rounded = std::lround(f);
    if (std::find(frames_used.begin(), frames_used.end(), rounded) != frames_used.end())
      throw ConfigError("delays_ms (--delays-ms)",
                        value + ", " + std::to_string(rounded) + " frames again",
                        "delays that differ by at least one whole frame");
    frames_used.push_back(rounded);
  }
  if (frames_used.empty()) throw ConfigError("delays_ms (--delays-ms)", "''", "at least one delay");
  std::sort(frames_used.begin(), frames_used.end());
  for (long f : frames_used) o.est.delays_s.push_back(double(f) / g.frame_rate_hz());
  o.est.boiling = boiling_of(o.boiling, o.boiling_scale, o.boiling_step_ms);
  check_time_step_keys(o.est.dt_threshold, o.est.dt_min_fraction, o.dt_max_ms);
  check_max_steps_key(o.dt_max_steps);
  o.est.dt_max_s = o.dt_max_ms * 1e-3;
  o.est.dt_max_steps = o.dt_max_steps;
  const auto t0 = std::chrono::steady_clock::now();
  const wind::Result result = wind::estimate_winds(g, c.atmosphere, o.est);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  nlohmann::json j, layers = nlohmann::json::array();
  WindTruth truth;
  for (const wind::LayerWind& w : result.layers) {
    const auto& e = w.estimate;
    std::vector<double> delays_s;
    for (int f : e.delays_frames) delays_s.push_back(f / g.frame_rate_hz());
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
                        {"delay_used", e.used},
                        {"cn2_fraction", w.cn2_fraction},
                        {"decay_fitted", e.decay_fitted},
                        {"decay_rate_per_s", e.decay_rate_per_s},
                        {"decay_intercept", e.decay_intercept}};
    // The delay at which this layer's decay ratio falls to the threshold.
    l["decay_dt_ms"] =
        e.decay_fitted && e.decay_rate_per_s > 0
            ? nlohmann::json(std::log(1 / o.est.dt_threshold) / e.decay_rate_per_s * 1e3)
            : nlohmann::json(nullptr);
    if (w.has_truth) {
      truth.add(l, e.vx_ms, e.vy_ms, w.true_x_ms, w.true_y_ms);
      l["true_decay_rate_per_s"] = w.true_decay_rate_per_s;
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
  j["rms_error_ms"] = truth.rms();
  j["boiling"] = boiling_json(o.est.boiling);
  auto step = [&](const wind::TimeStep& t) {
    return nlohmann::json{{"dt_ms", t.dt_s * 1e3},
                          {"frames", t.frames},
                          {"limiting_layer", t.limiting_layer},
                          {"threshold", o.est.dt_threshold},
                          {"min_fraction", o.est.dt_min_fraction},
                          {"max_ms", o.dt_max_ms}};
  };
  j["time_step"] = step(result.time_step);
  j["time_step"]["previous_steps"] = result.previous_steps.steps;
  j["time_step"]["fastest_layer"] = result.previous_steps.fastest_layer;
  j["time_step"]["max_steps"] = result.max_steps;
  // The layers that matter to the rule whose decay could not be fitted (they bound nothing).
  std::vector<int> unfitted;
  for (std::size_t l = 0; l < result.layers.size(); ++l)
    if (result.layers[l].cn2_fraction >= o.est.dt_min_fraction &&
        !result.layers[l].estimate.decay_fitted)
      unfitted.push_back(int(l));
  j["time_step"]["unfitted_layers"] = unfitted;
  j["true_time_step"] = o.est.boiling.model == sim::Boiling::Model::kFrozen
                            ? nlohmann::json(nullptr)
                            : step(result.true_time_step);
  j["seconds"] = seconds;
  if (raw != nullptr) *raw = result;
  return j;
}

nlohmann::json slodar(const Configuration& c, const SlodarRequest& o) {
  const SystemGeometry& g = c.geometry;
  if (const int i = slodar::first_bad_altitude(o.fit.altitudes_m); i >= 0)
    throw ConfigError("altitudes_km (--altitudes-km)",
                      format_number(o.fit.altitudes_m[std::size_t(i)] / 1e3) + " km",
                      "finite altitudes >= 0, ascending");
  // The pairs the geometry offers (its WFS): a configuration's fault when there is none.
  int candidates = 0;
  for (int a = 0; a < g.n_wfs(); ++a)
    for (int b = a + 1; b < g.n_wfs(); ++b) {
      const GuideStar &sa = g.wfs()[std::size_t(a)].star, &sb = g.wfs()[std::size_t(b)].star;
      candidates += sa.is_lgs() == sb.is_lgs() ? 1 : 0;
    }
  if (candidates == 0)
    throw ConfigError("wfs", std::to_string(g.n_wfs()) + " WFS with no two of one kind",
                      "a pair of WFS in different directions with one guide-star range "
                      "(SLODAR correlates their slopes)");
  slodar::Options fit = o.fit;
  for (double ms : o.delays_ms) {
    const double f = ms * 1e-3 * g.frame_rate_hz();
    const std::string value = format_number(ms) + " ms (" + format_number(f) + " frames at " +
                              format_number(g.frame_rate_hz()) + " Hz)";
    if (!std::isfinite(f) || f < 0.5 || f >= o.sim.frames - 0.5)
      throw ConfigError("delays_ms (--delays-ms)", value,
                        "delays that round to 1 to --frames - 1 whole frames");
    const int rounded = int(std::lround(f));
    if (!fit.delays_frames.empty() && rounded <= fit.delays_frames.back())
      throw ConfigError("delays_ms (--delays-ms)", value,
                        "ascending delays that differ by at least one whole frame");
    fit.delays_frames.push_back(rounded);
  }
  const auto t0 = std::chrono::steady_clock::now();
  const slodar::SimResult r = slodar::estimate_profile(g, c.atmosphere, fit, o.sim);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const slodar::Profile& p = r.profile;
  nlohmann::json bins = nlohmann::json::array(), layers = nlohmann::json::array(),
                 pairs = nlohmann::json::array();
  for (std::size_t i = 0; i < p.altitude_m.size(); ++i)
    bins.push_back({{"altitude_m", p.altitude_m[i]},
                    {"cn2_fraction", p.fraction[i]},
                    {"cn2_dh_m13", p.cn2_dh_m13[i]}});
  double worst = 0.0;
  for (std::size_t l = 0; l < r.layer_altitude_m.size(); ++l) {
    const double f = r.on_layers.fraction[l];
    layers.push_back({{"altitude_m", r.layer_altitude_m[l]},
                      {"cn2_fraction", f},
                      {"cn2_dh_m13", r.on_layers.cn2_dh_m13[l]},
                      {"true_cn2_fraction", r.true_layer_fraction[l]}});
    worst = std::max(worst, std::abs(f - r.true_layer_fraction[l]));
  }
  for (const slodar::Pair& q : p.pairs) {
    nlohmann::json x = {{"wfs", {q.a, q.b}}, {"used", q.used}};
    if (!q.used) x["why_not"] = q.why_not;
    if (q.a != q.b) x["baseline_arcsec"] = q.baseline_rad / kArcsec;
    if (q.used && q.a != q.b) {
      x["resolution_m"] = q.resolution_m;
      x["max_altitude_m"] = q.max_altitude_m;
    }
    if (q.used) x["offsets"] = q.offsets;
    pairs.push_back(x);
  }
  nlohmann::json j;
  j["config"] = g.name();
  j["frames"] = p.frames;
  j["realisations"] = o.sim.realisations;
  j["seconds_simulated"] = o.sim.frames / g.frame_rate_hz();  // per realisation
  j["noise"] = o.sim.noise;
  j["seed"] = o.sim.seed;
  j["r0_m"] = p.r0_m;
  j["true_r0_m"] = r.true_r0_m;
  j["r0_error"] = p.r0_m / r.true_r0_m - 1.0;
  j["layers_r0_m"] = r.on_layers.r0_m;  // the fit at the layers' own
  j["layers_relative_residual"] = r.on_layers.relative_residual;
  j["cn2_dh_total_m13"] = std::accumulate(p.cn2_dh_m13.begin(), p.cn2_dh_m13.end(), 0.0);
  j["altitudes"] = bins;
  j["layers"] = layers;
  j["max_fraction_error"] = worst;
  j["pairs"] = pairs;
  j["relative_residual"] = p.relative_residual;
  if (!r.winds.empty()) {
    nlohmann::json winds = nlohmann::json::array();
    WindTruth truth;
    for (const slodar::CrossCorrelationWind& w : r.winds) {
      nlohmann::json x = {{"altitude_m", w.altitude_m}, {"wind_x_ms", w.vx_ms},
                          {"wind_y_ms", w.vy_ms},       {"reliable", w.reliable},
                          {"shift_x_m", w.shift_x_m},   {"shift_y_m", w.shift_y_m},
                          {"delay_used", w.used}};
      for (const Layer& a : c.atmosphere.layers)
        if (std::abs(a.altitude_m - w.altitude_m) < 1e-6)
          truth.add(x, w.vx_ms, w.vy_ms, a.wind_x_ms, a.wind_y_ms);
      winds.push_back(x);
    }
    std::vector<double> delays_s;
    for (int f : fit.delays_frames) delays_s.push_back(f / g.frame_rate_hz());
    j["delays_s"] = delays_s;
    j["winds"] = winds;
    j["winds_rms_error_ms"] = truth.rms();
  }
  j["seconds"] = seconds;
  return j;
}

}  // namespace tomo::summary
