// The reconstructor's command-line options (command.hpp), shared by tomo run and reconstruct.
#include "operators/forward_model.hpp"
#include "tools/tomo/command.hpp"

namespace tomo::cli {

void ReconstructorFlags::add_to(CLI::App& sub) {
  sub.add_option("--threads", threads, "OpenMP threads (0: all)")->check(thread_count());
  sub.add_option("--iterations", iterations, "PCG iterations per frame")
      ->check(count_in(1, kMaxIterations));
  sub.add_option("--warm-start", warm, "cold, previous or advected")
      ->check(CLI::IsMember({to_string(WarmStart::kNone), to_string(WarmStart::kPrevious),
                             to_string(WarmStart::kAdvected)}));
  sub.add_option("--preconditioner", preconditioner, kPreconditionerNames)
      ->check(preconditioner_name());
  sub.add_option("--precision", precision, "float or double")
      ->check(CLI::IsMember({"float", "double"}));
  sub.add_option("--fft-plan", fft_plan,
                 "estimate (bit-reproducible) or measure (FFTW times candidate plans: faster, "
                 "reproducible within one process only)")
      ->check(CLI::IsMember({"estimate", "measure"}));
  sub.add_option("--fft-wisdom", fft_wisdom,
                 "FFTW wisdom file for the preconditioner's plans (one per precision): plans "
                 "it lacks are measured and added; any run planning from it gets the same "
                 "plans, so measured speed with reproducible bits")
      ->check([](const std::string& path) {
        return path.empty() ? std::string("expected the path of a wisdom file, got ''")
                            : std::string();
      });
  sub.add_option("--outlier-sigma", outlier_sigma,
                 "reject a subaperture whose slope exceeds this many expected rms (noise and "
                 "turbulence) for that frame; 0: no such test")
      ->check(finite_in(0, 1e6));
  sub.add_option("--max-slope-rad", max_slope_rad,
                 "reject a subaperture whose slope exceeds this angle (the WFS's range) for "
                 "that frame; 0: none")
      ->check(finite_in(0, 1));
  sub.add_option("--residual-period", residual_period,
                 "frames between recomputations of the first residual b - A x0 (with the "
                 "previous solution as the start it is otherwise carried from the last frame, "
                 "one A per frame fewer); 1: every frame")
      ->check(count_in(1, kMaxResidualPeriod));
  sub.add_option("--coarse-spacing", coarse_spacing,
                 "fd-coarse: fine nodes between the coarse nodes of each layer (smaller: fewer "
                 "iterations, a larger coarse system)")
      ->check(count_in(kMinCoarseSpacing, kMaxCoarseSpacing));
  sub.add_option("--coarse-layer-spacings", coarse_layer_spacings,
                 "fd-coarse: one coarse spacing per layer, in the configuration's layer order, "
                 "e.g. 2,2,4,4,4,4,4 (replaces --coarse-spacing)")
      ->delimiter(',')
      ->check(count_in(kMinCoarseSpacing, kMaxCoarseSpacing));
  sub.add_option("--start-iterations", start_iterations,
                 "iterations of the start frames (the first, cold, and the first whose history "
                 "holds every offset; 0: --iterations)")
      ->check(count_in(0, kMaxIterations));
  sub.add_option("--start-preconditioner", start_preconditioner,
                 std::string("the start frames' preconditioner (default: --preconditioner): ") +
                     kPreconditionerNames)
      ->check(preconditioner_name());
  sub.add_flag("--fd-in-float", fd_in_float,
               "run the FD preconditioner in float (with --precision double; float runs always "
               "do): the right-hand side, A and the iterations stay double");
}

ReconstructorOptions ReconstructorFlags::options() const {
  const PreconditionerKind kind = parse_preconditioner(preconditioner).value();  // checked by CLI
  if (fd_in_float && kind != PreconditionerKind::kFourier)
    throw ConfigError("--fd-in-float", "'--preconditioner " + preconditioner + "'",
                      "--preconditioner fd");
  ReconstructorOptions ro;
  ro.iterations = iterations;
  ro.threads = threads;
  ro.warm_start = parse_warm_start(warm).value();  // checked by CLI
  ro.preconditioner = kind;
  ro.fourier.planning = {.measure = fft_plan == "measure", .wisdom_file = fft_wisdom};
  ro.fourier_in_float = fd_in_float;
  ro.outlier_sigma = outlier_sigma;
  ro.max_slope_rad = max_slope_rad;
  ro.coarse_spacing = coarse_spacing;
  ro.coarse_layer_spacings = coarse_layer_spacings;
  ro.start_iterations = start_iterations;
  if (!start_preconditioner.empty())
    ro.start_preconditioner = parse_preconditioner(start_preconditioner).value();  // checked
  ro.residual_period = residual_period;
  return ro;
}

void ReconstructorFlags::describe(nlohmann::json& j, const SystemGeometry& g) const {
  j["threads"] = threads > 0 ? threads : ForwardModel<float>(g, 0).threads();
  j["iterations_per_frame"] = iterations;
  j["warm_start"] = warm;
  j["preconditioner"] = preconditioner;
  j["precision"] = precision;
  using enum PreconditionerKind;
  const PreconditionerKind kind = parse_preconditioner(preconditioner).value();  // checked by CLI
  const bool coarse =
      kind == kTwoLevel ||
      (!start_preconditioner.empty() && parse_preconditioner(start_preconditioner) == kTwoLevel);
  j["fd_precision"] = kind == kTwoLevel  ? nlohmann::json(precision)
                      : kind != kFourier ? nlohmann::json()
                      : fd_in_float      ? nlohmann::json("float")
                                         : nlohmann::json(precision);
  j["fft_plan"] = fft_wisdom.empty() ? fft_plan : "wisdom";
  j["fft_wisdom"] = fft_wisdom.empty() ? nlohmann::json() : nlohmann::json(fft_wisdom);
  j["outlier_sigma"] = outlier_sigma;
  j["max_slope_rad"] = max_slope_rad;
  j["residual_period"] = residual_period;
  j["start_iterations"] = start_iterations;
  j["start_preconditioner"] =
      start_preconditioner.empty() ? nlohmann::json() : nlohmann::json(start_preconditioner);
  j["coarse_spacing"] =
      coarse && coarse_layer_spacings.empty() ? nlohmann::json(coarse_spacing) : nlohmann::json();
  j["coarse_layer_spacings"] = coarse && !coarse_layer_spacings.empty()
                                   ? nlohmann::json(coarse_layer_spacings)
                                   : nlohmann::json();
}

}  // namespace tomo::cli
