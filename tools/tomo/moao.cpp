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

#include <cstdio>
#include <map>
#include <string>

#include "io/telemetry_files.hpp"
#include "tools/summaries/summaries.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"

namespace tomo::cli {
namespace {

struct MoaoCliOptions {
  CommonOptions common;
  summary::MoaoRequest request;
  std::string out;  // FITS file of the pictures (empty: none)
};

// The pictures (moao::Images) and the Strehl of every direction, to a FITS file
// (docs/file-formats.md).
void write_pictures(const std::string& path, const moao::Result& r, const nlohmann::json& j,
                    const io::Provenance& p) {
  const moao::Images& im = r.images;
  const auto n_dir = Index(r.directions.size());
  const Grid& fine = im.fine;
  io::FitsWriter w(path);
  w.begin_image("PSF", io::Pixel::kFloat32, {2 * fine.nx, 2 * fine.ny, n_dir, 2});
  w.key("BUNIT", "", "relative to the perfect PSF's peak: the peak is the Strehl ratio");
  w.key("WAVELEN", j["wavelength_m"].get<double>(), "[m] PSF and Strehl wavelength");
  w.key("PIXRAD", im.psf_pixel_rad, "[rad] PSF pixel scale");
  w.key("PIXSCALE", im.psf_pixel_rad / kArcsec, "[arcsec] PSF pixel scale");
  w.key("CENTREX", fine.nx, "0-based pixel of the zero frequency (x)");
  w.key("CENTREY", fine.ny, "0-based pixel of the zero frequency (y)");
  w.key("NFRAMES", j["frames"].get<int>(), "frames averaged (long exposure)");
  io::write_provenance_keys(w, p);
  w.comment("Axes: [reconstructor (0 single, 1 multi time-step), direction (STREHL), y, x].");
  for (int which = 0; which < 2; ++which)
    for (Index d = 0; d < n_dir; ++d) {
      const Eigen::ArrayXXf a = im.psf[std::size_t(d)][std::size_t(which)].cast<float>();
      w.write(a.data(), a.size());
    }
  const int table = w.begin_table("STREHL",
                                  {{"X_ARCSEC", "1D", "arcsec"},
                                   {"Y_ARCSEC", "1D", "arcsec"},
                                   {"STREHL_S", "1D", ""},
                                   {"STREHL_M", "1D", ""},
                                   {"RESID_S", "1D", "nm"},
                                   {"RESID_M", "1D", "nm"}},
                                  n_dir);
  (void)table;
  for (Index d = 0; d < n_dir; ++d) {
    const moao::DirectionResult& x = r.directions[std::size_t(d)];
    const double v[] = {
        x.direction.x_rad / kArcsec, x.direction.y_rad / kArcsec, x.strehl_single, x.strehl_multi,
        x.residual_nm_single,        x.residual_nm_multi};
    for (int c = 0; c < 6; ++c) w.write_column(c, d, &v[c], 1);
  }
  w.comment("Per direction: the long-exposure Strehl ratio and the residual rms of the single");
  w.comment("(_S) and the multi (_M) time-step reconstructor: the Strehl map over the field.");
  w.begin_image("RESIDUAL", io::Pixel::kFloat32, {fine.nx, fine.ny, n_dir, 2});
  w.key("BUNIT", "m", "residual OPD, NaN outside the pupil");
  w.key("FRAME", im.residual_frame, "evaluated frame (0-based, after the burn-in)");
  io::write_grid_keys(w, fine);
  for (int which = 0; which < 2; ++which)
    for (Index d = 0; d < n_dir; ++d) {
      const Eigen::VectorXf v = im.residual[std::size_t(d)][std::size_t(which)].cast<float>();
      w.write(v.data(), v.size());
    }
  io::write_config_extension(w, p);
  w.commit();
}

int run_moao(const MoaoCliOptions& o) {
  // --threads bounds the whole run: the telemetry simulation uses OpenMP's default count.
  if (o.request.sim.threads > 0) omp_set_num_threads(o.request.sim.threads);
  if (!o.out.empty()) io::check_output_path(o.out);  // before minutes of simulation
  auto request = o.request;
  request.sim.images = !o.out.empty();
  Progress progress("tomo moao: frames", 0, o.common.quiet);
  request.sim.progress = [&progress](int done, int total) { progress.update(done, total); };
  moao::Result raw;
  nlohmann::json j = summary::moao(o.common.load_all(), request, &raw);
  progress.finish();
  if (!o.out.empty()) {
    write_pictures(o.out, raw, j, {"tomo moao", j["config"].get<std::string>(), o.common.resolved});
    j["out"] = o.out;
  }
  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: MOAO over %d frames (after %d), lag %d frames, Strehl at %.3g um; "
              "multi time-step offsets",
              j["config"].get<std::string>().c_str(), j["frames"].get<int>(),
              j["burn_in"].get<int>(), j["lag_frames"].get<int>(), o.request.wavelength_um);
  for (int f : j["time_offsets_frames"]) std::printf(" %d", f);
  std::printf(" frames\n%10s %14s %14s %8s\n", "radius [\"]", "Strehl single", "Strehl multi",
              "k_SR");
  auto k_text = [](const nlohmann::json& k) {
    char text[32] = "n/a";
    if (!k.is_null()) std::snprintf(text, sizeof text, "%.3f", k.get<double>());
    return std::string(text);
  };
  for (const auto& p : j["field"])
    std::printf("%10.1f %14.4f %14.4f %8s\n", p["radius_arcsec"].get<double>(),
                p["strehl_single"].get<double>(), p["strehl_multi"].get<double>(),
                k_text(p["k_sr"]).c_str());
  const nlohmann::json& mean = j["mean"];
  std::printf("%10s %14.4f %14.4f %8s   (k_SR averaged over the radii: %s; %.0f s)\n", "field",
              mean["strehl_single"].get<double>(), mean["strehl_multi"].get<double>(),
              k_text(mean["k_sr"]).c_str(), k_text(mean["k_sr_over_radii"]).c_str(),
              j["seconds"].get<double>());
  if (j.contains("online")) {
    const nlohmann::json& on = j["online"];
    std::printf("on-line model: Strehl %.4f over the field, k_SR %s (over the radii %s); %d "
                "window(s), %d update(s) applied, rms wind error at the end %s m/s\n",
                mean["strehl_online"].get<double>(), k_text(mean["k_sr_online"]).c_str(),
                k_text(mean["k_sr_online_over_radii"]).c_str(), on["windows"].get<int>(),
                on["applied"].get<int>(), k_text(on["rms_wind_error_ms"]).c_str());
  }
  const int not_ok_single = j["frames_not_ok"]["single"],
            not_ok_multi = j["frames_not_ok"]["multi"];
  if (not_ok_single + not_ok_multi > 0)
    std::printf("warning: frames with a solver status that was not ok: %d single, %d multi\n",
                not_ok_single, not_ok_multi);
  return 0;
}

void add_moao(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<MoaoCliOptions>();
  CLI::App* sub = app.add_subcommand(
      "moao", "end-to-end MOAO simulation: Strehl over the field, single vs multi time-step");
  o->common.add_to(*sub);
  summary::MoaoRequest& r = o->request;
  moao::Options& s = r.sim;
  sub->add_option("--frames", s.frames, "frames evaluated (after the burn-in)")
      ->check(CLI::Range(1, 1000000));
  sub->add_option("--burn-in", s.burn_in, "frames reconstructed before the evaluation")
      ->check(CLI::Range(0, 1000000));
  sub->add_option("--lag-frames", s.lag_frames,
                  "frames between the slopes and the DM shape they give meeting the turbulence")
      ->check(CLI::Range(0, 10000));
  sub->add_option("--wavelength-um", r.wavelength_um, "Strehl wavelength, micrometres")
      ->check(positive_number());
  sub->add_option("--radii", r.radii_arcsec, "field radii, arcsec (comma-separated)")
      ->delimiter(',')
      ->check(CLI::Range(0.0, 3600.0));
  sub->add_option("--azimuths", r.azimuths, "directions per radius > 0")->check(CLI::Range(1, 360));
  sub->add_option("--angle0-deg", r.angle0_deg, "position angle of the first azimuth, deg")
      ->check(CLI::Range(-360.0, 360.0));
  sub->add_option("--fine-sampling", s.fine_sampling,
                  "residual points per actuator pitch (the DM's fitting error)")
      ->check(count_in(1, moao::kMaxFineSampling));
  sub->add_option("--iterations", s.iterations, "PCG iterations per frame")
      ->check(count_in(1, kMaxIterations));
  sub->add_option("--precision", r.precision, "float or double")
      ->check(CLI::IsMember({"float", "double"}));
  sub->add_option("--threads", s.threads, "OpenMP threads (0: all)")->check(thread_count());
  sub->add_option("--wind-error-parallel", s.wind_error_parallel_ms,
                  "m/s added to every layer's wind speed in the multi time-step model")
      ->check(CLI::Range(-100.0, 100.0));
  sub->add_option("--wind-error-perpendicular", s.wind_error_perpendicular_ms,
                  "m/s added across every layer's wind (90 deg counter-clockwise) in that model")
      ->check(CLI::Range(-100.0, 100.0));
  sub->add_flag("--wind-from-estimate", r.wind_from_estimate,
                "give the multi time-step model the winds estimated by tomo wind's method (on "
                "another realisation of the same atmosphere) instead of the configured ones");
  sub->add_flag("--dt-from-estimate", r.dt_from_estimate,
                "give the multi time-step model the dt chosen from the layers' decay rates "
                "that tomo wind's method estimates (on another realisation of the same "
                "atmosphere): its N past steps at j dt / N, N from the estimated winds (at most "
                "--dt-max-steps)");
  add_time_step_options(*sub, r.dt_threshold, r.dt_min_fraction, r.dt_max_ms, r.dt_max_steps);
  CLI::Option* online = sub->add_flag(
      "--online", s.online,
      "also a multi time-step reconstructor whose model starts with no wind and takes "
      "the winds the engine's estimator thread finds on its layers, window after "
      "window (k_sr_online, and \"online\")");
  sub->add_option("--online-window-s", s.online_estimator.window_s,
                  "--online: the estimator's window, s")
      ->check(finite_in(0.01, 3600))
      ->needs(online);
  sub->add_option("--online-delays-ms", r.online_delays_ms,
                  "--online: the layer correlation's delays, ms (comma-separated)")
      ->delimiter(',')
      ->check(positive_number())
      ->needs(online);
  CLI::Option* profile =
      sub->add_flag("--online-profile", s.online_estimator.profile,
                    "--online: also the SLODAR profile of the slopes, to update_profile")
          ->needs(online);
  sub->add_option("--online-profile-window-s", s.online_estimator.profile_window_s,
                  "--online-profile: its window, s")
      ->check(finite_in(0.01, 3600))
      ->needs(profile);
  add_boiling_options(*sub, r.boiling, r.boiling_scale, r.boiling_step_ms);
  sub->add_option("--out", o->out,
                  "a FITS file of pictures: the long-exposure PSF of every direction, the "
                  "Strehl map over the field and the residual OPD of one frame");
  sub->add_option("--residual-frame", s.residual_frame,
                  "the evaluated frame (0-based) whose residual OPD --out writes (-1: the last)")
      ->check(CLI::Range(-1, 10000000));
  sub->add_option("--strehl-box-arcsec", r.strehl_box_arcsec,
                  "also the paper's Strehl: the long-exposure PSF's peak over its light in a "
                  "box of this side, against the perfect PSF's (1: the paper's; 0: none)");
  sub->add_option("--ee-box-arcsec", r.ee_box_arcsec,
                  "also the ensquared energy: the share of the long-exposure PSF's light in a "
                  "box of this side (0.14: the paper's on RAVEN; 0: none)");
  sub->add_option("--check-burn-in", s.check_burn_in,
                  "also a check pair on the same slopes and frames, started cold this many "
                  "frames before the evaluation (at most --burn-in): k_SR's change with the "
                  "burn-in alone (\"check\")")
      ->check(CLI::Range(0, 1000000));
  sub->add_option("--check-iterations", s.check_iterations,
                  "also a check pair on the same slopes and frames at this many PCG "
                  "iterations per frame: k_SR's change with the iterations alone (\"check\")")
      ->check(count_in(1, kMaxIterations));
  sub->add_option("--seed", s.seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", s.sim_oversampling,
                  "WFS phase samples per subaperture side")
      ->check(count_in(1, sim::kMaxSimOversampling));
  sub->add_flag("!--no-noise", s.noise, "noise-free slopes");
  sub->add_option("--noise-draw", s.noise_draw,
                  "gaussian: from each WFS's noise covariances; pixels: the centroider on "
                  "Poisson spot images (needs a detector model on every WFS)")
      ->transform(CLI::CheckedTransformer(std::map<std::string, sim::NoiseDraw>{
          {"gaussian", sim::NoiseDraw::kGaussian}, {"pixels", sim::NoiseDraw::kPixels}}));
  sub->callback([o, &exit_code] { exit_code = run_moao(*o); });
}
const bool registered = register_subcommand(&add_moao);

}  // namespace
}  // namespace tomo::cli
