// tomo simulate: frozen-flow Shack-Hartmann telemetry of a configuration's atmosphere written
// to a FITS file (docs/file-formats.md): the slopes (frames x n_slopes, float32, radians), the
// WFS layouts, the science directions, and with --truth the true science-direction OPD and,
// when the simulated layers are the reconstruction layers, the true layers on their grids.
//
// The telemetry is tomo run's for the same --frames, --seed and --sim-oversampling (its
// frames are those tomo run simulates when --frames is its telemetry length), so that
// tomo reconstruct on this file reproduces tomo run's accuracy pass. Frames are simulated and
// written one at a time (memory does not grow with --frames); --truth simulates the frames'
// true phases in a second pass.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "io/telemetry_files.hpp"
#include "sim/atmosphere.hpp"
#include "sim/telemetry.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"

namespace tomo::cli {
namespace {

struct SimulateOptions {
  CommonOptions common;
  int frames = 0;
  std::string out;
  bool truth = false;
  std::uint64_t seed = 1;
  int sim_oversampling = 2;
  bool noise = true;
  std::string noise_draw = "gaussian";
};

// The true layers go out when the simulated layers are the reconstruction layers (same
// altitudes, in order): layer l of the atmosphere sampled on grid l.
bool layers_match(const Configuration& c) {
  const auto& a = c.atmosphere.layers;
  const auto& r = c.geometry.layers();
  if (a.size() != r.size()) return false;
  for (std::size_t l = 0; l < a.size(); ++l)
    if (a[l].altitude_m != r[l].altitude_m) return false;
  return true;
}

int run_simulate(const SimulateOptions& o) {
  io::check_output_path(o.out);
  const Configuration c = o.common.load_all();
  const SystemGeometry& g = c.geometry;
  // The screens cover the wind's travel over the whole run: bounded to a day of telemetry.
  if (double(o.frames) / g.frame_rate_hz() > 86400)
    throw ConfigError("--frames",
                      std::to_string(o.frames) + " (" +
                          format_number(double(o.frames) / g.frame_rate_hz()) + " s at " +
                          format_number(g.frame_rate_hz()) + " Hz)",
                      "at most a day of telemetry (86400 s)");
  const auto t0 = std::chrono::steady_clock::now();
  sim::ScreenOptions so;
  so.duration_s = o.frames / g.frame_rate_hz();
  const sim::FrozenFlowAtmosphere atm(c, o.seed, so);
  const sim::NoiseDraw draw = sim::parse_noise_draw(o.noise_draw);
  const sim::ShTelemetry wfs(g, atm, o.sim_oversampling, o.seed + 1, o.noise, draw);

  const io::Provenance p{"tomo simulate", g.name(), o.common.resolved};
  io::FitsWriter w(o.out);
  io::begin_slopes(w, g, o.frames, p);
  w.key("SEED", std::int64_t(o.seed), "atmosphere seed (noise: SEED + 1)");
  w.key("NOISE", o.noise, "slope noise added");
  w.key("NOISEDRW", sim::to_string(draw), "noise from covariances or spot images");
  w.key("SIMOS", o.sim_oversampling, "phase samples per subaperture side");
  {
    Progress progress("tomo simulate: slopes", o.frames, o.common.quiet);
    Eigen::VectorXd s(g.n_slopes());
    std::vector<float> row(std::size_t(g.n_slopes()));
    for (int k = 0; k < o.frames; ++k) {
      wfs.frame(wfs.frame_time(k), s);
      for (Index i = 0; i < s.size(); ++i) row[std::size_t(i)] = float(s[i]);
      w.write(row.data(), Index(row.size()));
      progress.update(k + 1);
    }
    progress.finish();
  }
  io::write_wfs_tables(w, g);
  io::write_science_table(w, g.science());
  const bool with_layers = o.truth && layers_match(c);
  if (o.truth) {
    const Grid nodes = g.wfs()[0].nodes(g.oversampling());
    const auto n_sci = Index(g.science().size());
    const int opd_hdu =
        w.begin_image("TRUE_OPD", io::Pixel::kFloat64, {nodes.size(), n_sci, o.frames});
    w.key("BUNIT", "m", "optical path difference");
    io::write_grid_keys(w, nodes);
    w.comment("Frame k, direction d (extension SCIENCE): the true aperture-plane OPD on the");
    w.comment("nodes of the reconstructed science OPD (tomo reconstruct's SCIENCE_OPD).");
    int layer_hdu = -1;
    if (with_layers) {
      layer_hdu = w.begin_image("TRUE_LAYERS", io::Pixel::kFloat64, {g.n_unknowns(), o.frames});
      w.key("BUNIT", "m", "optical path difference of each layer");
      w.comment("Frame k: the simulated layers sampled on the reconstruction grids");
      w.comment("(extension LAYERGRID), the unknowns of tomo reconstruct's LAYERS.");
    }
    Progress progress("tomo simulate: truth", o.frames, o.common.quiet);
    Eigen::VectorXd opd(nodes.size());
    std::vector<double> layers(std::size_t(with_layers ? g.n_unknowns() : 0));
    for (int k = 0; k < o.frames; ++k) {
      const double t = wfs.frame_time(k);
      w.select(opd_hdu);
      for (const Direction& d : g.science()) {
        wfs.science_phase(d, t, nodes, opd);
        w.write(opd.data(), opd.size());
      }
      if (with_layers) {
        for (int l = 0; l < g.n_layers(); ++l) {
          const Grid& grid = g.grids()[std::size_t(l)];
          double* out = layers.data() + g.layer_offset(l);
          for (int j = 0; j < grid.ny; ++j)
            for (int i = 0; i < grid.nx; ++i)
              out[Index(j) * grid.nx + i] = atm.opd(l, grid.x(i), grid.y(j), t);
        }
        w.select(layer_hdu);
        w.write(layers.data(), Index(layers.size()));
      }
      progress.update(k + 1);
    }
    progress.finish();
    if (with_layers) io::write_layer_grid_table(w, g);
  }
  io::write_config_extension(w, p);
  w.commit();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  nlohmann::json j;
  j["config"] = g.name();
  j["out"] = o.out;
  j["frames"] = o.frames;
  j["n_slopes"] = g.n_slopes();
  j["n_wfs"] = g.n_wfs();
  j["seed"] = o.seed;
  j["noise"] = o.noise;
  j["noise_draw"] = sim::to_string(draw);
  j["sim_oversampling"] = o.sim_oversampling;
  j["truth"] = o.truth;
  j["true_layers"] = with_layers;
  j["seconds"] = seconds;
  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: %d frames of %td slopes written to %s%s (%.1f s)\n", g.name().c_str(), o.frames,
              g.n_slopes(), o.out.c_str(),
              o.truth ? (with_layers ? " with the true OPD and layers" : " with the true OPD") : "",
              seconds);
  return 0;
}

void add_simulate(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<SimulateOptions>();
  CLI::App* sub = app.add_subcommand(
      "simulate", "simulate frozen-flow SH-WFS telemetry and write it to a FITS file");
  o->common.add_to(*sub);
  sub->add_option("--frames", o->frames, "frames to simulate")
      ->required()
      ->check(CLI::Range(1, 100000000));
  sub->add_option("--out", o->out, "the FITS file to write")->required();
  sub->add_flag("--truth", o->truth,
                "also write the true science OPD (and the true layers when the simulated "
                "layers are the reconstruction layers)");
  sub->add_option("--seed", o->seed, "atmosphere seed (the noise uses seed + 1)");
  sub->add_option("--sim-oversampling", o->sim_oversampling,
                  "WFS phase samples per subaperture side")
      ->check(count_in(1, sim::kMaxSimOversampling));
  sub->add_flag("!--no-noise", o->noise, "noise-free slopes");
  sub->add_option("--noise-draw", o->noise_draw,
                  "gaussian: from each WFS's noise covariances; pixels: the centroider on "
                  "Poisson spot images (needs a detector model on every WFS)")
      ->check(CLI::IsMember({"gaussian", "pixels"}));
  sub->callback([o, &exit_code] { exit_code = run_simulate(*o); });
}
const bool registered = register_subcommand(&add_simulate);

}  // namespace
}  // namespace tomo::cli
