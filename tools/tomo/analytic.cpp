// tomo analytic: the analytic tomographic error of the single and the multi time-step
// reconstructors (paper Section 2.C, Eq. 2C-1) in the configured science directions, with
// dense matrices (tools/analytic/analytic.hpp; the summary is tools/summaries'). Refuses
// configurations whose dense matrices would not fit in half the physical memory, naming the
// sizes.
//
// JSON (--json): "single" and "multi" hold sigma_tomo_nm, sigma_geo_nm and sigma_noise_nm
// (one value per direction) for the regulariser named by "regulariser" (the L^T L Laplacian
// whenever it was evaluated); "exact_prior" holds the same for A = M^T C^-1 M + Sigma_phi^-1.
#include <cstddef>
#include <cstdio>
#include <memory>
#include <string>

#include "tools/summaries/summaries.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"

namespace tomo::cli {

namespace {

struct AnalyticCliOptions {
  CommonOptions common;
  summary::AnalyticRequest request;
};

// The table of one regulariser: `single` and `multi` are summary entries (errors per direction).
void print_table(const char* title, const nlohmann::json& single, const nlohmann::json& multi) {
  std::printf("\n%s\n", title);
  std::printf("  direction [arcsec]   %-30s %-30s\n", "single: tomo  geo  noise [nm]",
              "multi: tomo  geo  noise [nm]");
  const nlohmann::json& dirs = single["directions_arcsec"];
  for (std::size_t k = 0; k < dirs.size(); ++k) {
    std::printf("  (%7.1f, %7.1f)   %8.2f %8.2f %8.2f    %8.2f %8.2f %8.2f\n",
                dirs[k][0].get<double>(), dirs[k][1].get<double>(),
                single["sigma_tomo_nm"][k].get<double>(), single["sigma_geo_nm"][k].get<double>(),
                single["sigma_noise_nm"][k].get<double>(), multi["sigma_tomo_nm"][k].get<double>(),
                multi["sigma_geo_nm"][k].get<double>(), multi["sigma_noise_nm"][k].get<double>());
  }
}

int run_analytic(const AnalyticCliOptions& o) {
  summary::AnalyticRequest request = o.request;
  Progress progress("tomo analytic: stages", 0, o.common.quiet);
  request.progress = [&progress](int done, int total) { progress.update(done, total); };
  const nlohmann::json j = summary::analytic(o.common.load(), request);
  progress.finish();
  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: analytic tomographic error (Eq. 2C-1, piston/tip/tilt removed)\n",
              j["name"].get<std::string>().c_str());
  std::printf("unknowns %td, slopes %td (single) / %td (multi), %td aperture nodes, offsets [s]:",
              j["n_unknowns"].get<std::ptrdiff_t>(), j["n_slopes_single"].get<std::ptrdiff_t>(),
              j["n_slopes_multi"].get<std::ptrdiff_t>(),
              j["n_aperture_nodes"].get<std::ptrdiff_t>());
  for (double s : j["time_offsets_s"]) std::printf(" %g", s);
  std::printf("\nuncorrected (PTT removed) [nm]:");
  for (double u : j["sigma_uncorrected_nm"]) std::printf(" %.2f", u);
  std::printf("\n");
  // "single" and "multi" are the Laplacian's whenever it was evaluated; "exact_prior" the
  // exact prior's whenever that was.
  const bool laplacian = j["regulariser"] == "laplacian";
  if (laplacian) print_table("L^T L regulariser (the engine's)", j["single"], j["multi"]);
  if (j.contains("exact_prior"))
    print_table("exact prior Sigma_phi^-1 (MMSE)", j["exact_prior"]["single"],
                j["exact_prior"]["multi"]);
  std::printf("\n%.1f s, %.1f MiB of dense matrices\n", j["seconds"].get<double>(),
              j["memory_bytes"].get<double>() / 1048576.0);
  return 0;
}

void add_analytic(CLI::App& app, int& exit_code) {
  auto opts = std::make_shared<AnalyticCliOptions>();
  opts->common.config = "analytic_3ngs";  // the paper's analytic model
  CLI::App* sub = app.add_subcommand(
      "analytic", "analytic tomographic error (paper Eq. 2C-1) with dense matrices");
  opts->common.add_to(*sub);
  sub->add_option("--regulariser", opts->request.regulariser,
                  "laplacian (L^T L, the engine's), exact (Sigma_phi^-1) or both")
      ->check(CLI::IsMember({"laplacian", "exact", "both"}))
      ->capture_default_str();
  sub->add_option("--threads", opts->request.threads, "threads of the dense algebra (0: all)");
  sub->callback([opts, &exit_code] { exit_code = run_analytic(*opts); });
}
const bool registered = register_subcommand(&add_analytic);

}  // namespace

}  // namespace tomo::cli
