// tomo analytic: the analytic tomographic error of the single and the multi time-step
// reconstructors (paper Section 2.C, Eq. 2C-1) in the configured science directions, with
// dense matrices (tools/analytic/analytic.hpp). Refuses configurations whose dense matrices would not
// fit in half the physical memory, naming the sizes.
//
// JSON (--json): "single" and "multi" hold sigma_tomo_nm, sigma_geo_nm and sigma_noise_nm
// (one value per direction) for the regulariser named by "regulariser" (the L^T L Laplacian
// whenever it was evaluated); "exact_prior" holds the same for A = M^T C^-1 M + Sigma_phi^-1.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include "tools/analytic/analytic.hpp"
#include "tools/tomo/command.hpp"

namespace tomo::cli {

namespace {

struct AnalyticCliOptions {
  CommonOptions common;
  std::string regulariser = "both";
  int threads = 0;
};

double nm(double m2) { return std::sqrt(m2) * 1e9; }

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

void print_table(const char* title, const TomographicError& single, const TomographicError& multi,
                 const AnalyticResult& r) {
  std::printf("\n%s\n", title);
  std::printf("  direction [arcsec]   %-30s %-30s\n", "single: tomo  geo  noise [nm]",
              "multi: tomo  geo  noise [nm]");
  for (std::size_t k = 0; k < r.directions.size(); ++k) {
    std::printf("  (%7.1f, %7.1f)   %8.2f %8.2f %8.2f    %8.2f %8.2f %8.2f\n",
                r.directions[k].x_rad / kArcsec, r.directions[k].y_rad / kArcsec,
                nm(single.tomo_m2(k)), nm(single.geo_m2[k]), nm(single.noise_m2[k]),
                nm(multi.tomo_m2(k)), nm(multi.geo_m2[k]), nm(multi.noise_m2[k]));
  }
}

int run_analytic(const AnalyticCliOptions& o) {
  const SystemGeometry g = o.common.load();
  AnalyticOptions opts;
  opts.laplacian = o.regulariser != "exact";
  opts.exact = o.regulariser != "laplacian";
  opts.threads = o.threads;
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

  if (o.common.json) {
    print_json(j);
    return 0;
  }
  std::printf("%s: analytic tomographic error (Eq. 2C-1, piston/tip/tilt removed)\n",
              g.name().c_str());
  std::printf("unknowns %td, slopes %td (single) / %td (multi), %td aperture nodes, offsets [s]:",
              r.n_unknowns, r.n_slopes_single, r.n_slopes_multi, r.n_nodes);
  for (double s : offsets_s) std::printf(" %g", s);
  std::printf("\nuncorrected (PTT removed) [nm]:");
  for (double u : r.uncorrected_m2) std::printf(" %.2f", nm(u));
  std::printf("\n");
  if (opts.laplacian)
    print_table("L^T L regulariser (the engine's)", *r.laplacian_single, *r.laplacian_multi, r);
  if (opts.exact)
    print_table("exact prior Sigma_phi^-1 (MMSE)", *r.exact_single, *r.exact_multi, r);
  std::printf("\n%.1f s, %.1f MiB of dense matrices\n", r.seconds,
              static_cast<double>(r.memory_bytes) / 1048576.0);
  return 0;
}

void add_analytic(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<AnalyticCliOptions>();
  opts->common.config = "analytic_3ngs";  // the paper's analytic model
  CLI::App* sub = app.add_subcommand(
      "analytic", "analytic tomographic error (paper Eq. 2C-1) with dense matrices");
  opts->common.add_to(*sub);
  sub->add_option("--regulariser", opts->regulariser,
                  "laplacian (L^T L, the engine's), exact (Sigma_phi^-1) or both")
      ->check(CLI::IsMember({"laplacian", "exact", "both"}))
      ->capture_default_str();
  sub->add_option("--threads", opts->threads, "threads of the dense algebra (0: all)");
  sub->callback([opts, &exit_code] { exit_code = run_analytic(*opts); });
}
const bool registered = register_subcommand(&add_analytic);

}  // namespace

}  // namespace tomo::cli
