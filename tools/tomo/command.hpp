// Shared plumbing of the tomo subcommands: every subcommand takes a configuration (a file or
// a preset name), any number of --set key.path=value overrides and --json.
#pragma once

#include <CLI/CLI.hpp>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "engine/reconstructor.hpp"
#include "io/fits.hpp"
#include "preconditioners/preconditioner.hpp"
#include "sim/telemetry.hpp"

namespace tomo::cli {

struct CommonOptions {
  std::string config = "elt_8lgs_wide";  // the embedded default case
  std::vector<std::string> overrides;
  bool json = false;
  bool quiet = false;  // no progress on standard error

  void add_to(CLI::App& app) {
    app.add_option("config", config, "configuration file or preset name")->capture_default_str();
    app.add_option("--set", overrides, "override a configuration key: key.path=value")
        ->allow_extra_args(false);
    app.add_flag("--json", json, "print a machine-readable summary on standard output");
    app.add_flag("--quiet", quiet, "no progress on standard error");
  }
  [[nodiscard]] SystemGeometry load() const { return load_all().geometry; }
  // The geometry and the simulated atmosphere.
  [[nodiscard]] Configuration load_all() const {
    Configuration c = load_configuration(config, overrides, io::config_options());
    resolved = resolved_yaml(c);
    return c;
  }
  // The resolved configuration (YAML) of the last load, for the summaries.
  mutable std::string resolved;
};

// The exit status of tomo run and tomo reconstruct when a frame failed (its solution was not
// trustworthy: the solver broke down, or its result was not finite or not plausible); the
// outputs are complete, the summary counts the frames.
inline constexpr int kExitFramesFailed = 3;

// The real-time reconstructor's options on the command line, for tomo run and tomo reconstruct.

struct ReconstructorFlags {
  int threads = 0;
  int iterations = 2;
  std::string warm = "previous";
  std::string preconditioner = "fd";
  std::string precision = "float";
  std::string fft_plan = "estimate";
  std::string fft_wisdom;    // FFTW wisdom file (empty: none)
  bool fd_in_float = false;  // double: the FD preconditioner in float
  double outlier_sigma = ReconstructorOptions{}.outlier_sigma;
  double max_slope_rad = 0.0;
  int residual_period = ReconstructorOptions{}.residual_period;
  int coarse_spacing = ReconstructorOptions{}.coarse_spacing;
  std::vector<int> coarse_layer_spacings;  // empty: coarse_spacing on every layer
  int start_iterations = 0;
  std::string start_preconditioner;  // empty: --preconditioner

  void add_to(CLI::App& app);
  // The options (ConfigError for --fd-in-float without the FD preconditioner).
  [[nodiscard]] ReconstructorOptions options() const;
  // Adds what they were to a summary: threads (the count used), iterations_per_frame,
  // warm_start, preconditioner, precision, fd_precision, fft_plan, fft_wisdom,
  // outlier_sigma, max_slope_rad, residual_period, start_iterations, start_preconditioner (null: the same),
  // coarse_spacing or, when given, coarse_layer_spacings (with fd-coarse; the other null).
  void describe(nlohmann::json& j, const SystemGeometry& g) const;
};

// Each subcommand lives in its own file and registers itself at start-up:
//   static const bool registered = register_subcommand(&add_info);
// where add_info(app, exit_code) adds the subcommand to `app` and, when it runs, stores its
// exit code in `exit_code`.
using AddSubcommand = void (*)(CLI::App& app, int& exit_code);
bool register_subcommand(AddSubcommand add);
const std::vector<AddSubcommand>& subcommands();

// Checks a preconditioner name against the factory's (preconditioner.hpp), for
// --preconditioner and each of --preconditioners.
inline CLI::Validator preconditioner_name() {
  return CLI::Validator(
      [](std::string& name) -> std::string {
        if (parse_preconditioner(name)) return {};
        return "got '" + name + "', expected " + kPreconditionerNames;
      },
      kPreconditionerNames, "PRECONDITIONER");
}

// Bounds of the counts on the command line, checked before anything is built or simulated
// (the options' help shows them).
// (The iteration and oversampling bounds are the engine's: kMaxIterations, core/config.hpp, and
// sim::kMaxSimOversampling, sim/telemetry.hpp.)
inline constexpr long long kMaxFrames = 100'000'000;  // frames, burn-in, evaluation counts

// A whole number in [lo, hi]: the message names the value and the bounds as they are.
inline CLI::Validator count_in(long long lo, long long hi) {
  const std::string range = std::to_string(lo) + " to " + std::to_string(hi);
  return CLI::Validator(
      [lo, hi, range](std::string& text) -> std::string {
        long long v = 0;
        std::size_t used = 0;
        try {
          v = std::stoll(text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        if (used != text.size() || text.empty())
          return "got '" + text + "', expected a whole number from " + range;
        if (v < lo || v > hi) return "got " + text + ", expected " + range;
        return {};
      },
      "INT in " + range);
}
// A thread count: 0 (OpenMP's default) to max_threads().
inline CLI::Validator thread_count() { return count_in(0, max_threads()); }
// Reads all of `text` as a number; false when it is not one.
inline bool read_number(const std::string& text, double& v) {
  std::size_t used = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    return false;
  }
  return !text.empty() && used == text.size();
}
// A number > 0 (finite), named as it is.
inline CLI::Validator positive_number() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!read_number(text, v) || !(v > 0) || !std::isfinite(v))
          return "got '" + text + "', expected a finite number > 0";
        return {};
      },
      "NUMBER > 0");
}

// A finite number in [lo, hi], named as it is.
inline CLI::Validator finite_in(double lo, double hi) {
  const std::string range = format_number(lo) + " to " + format_number(hi);
  return CLI::Validator(
      [lo, hi, range](std::string& text) -> std::string {
        double v = 0;
        if (!read_number(text, v) || !(v >= lo && v <= hi))
          return "got '" + text + "', expected a number from " + range;
        return {};
      },
      "NUMBER in " + range);
}

// --boiling, --boiling-scale and --boiling-step-ms: the simulated atmosphere's boiling
// (sim/atmosphere.hpp), checked by the summaries (tools/summaries).
inline void add_boiling_options(CLI::App& sub, std::string& model, double& scale, double& step_ms) {
  sub.add_option("--boiling", model,
                 "the simulated turbulence: frozen (flow), paper (each layer decorrelates at "
                 "the rate of the paper's Eq. 3B-1 for its wind speed) or an e-folding time, s")
      ->capture_default_str();
  sub.add_option("--boiling-scale", scale, "a factor on the paper's boiling rate")
      ->check(positive_number());
  sub.add_option("--boiling-step-ms", step_ms, "the boiling keyframes' spacing, ms")
      ->check(finite_in(0.1, 1000));
}

// --dt-threshold, --dt-min-fraction, --dt-max-ms, --dt-max-steps: the rules that choose the
// multi time-step reconstructor's dt from the layers' decay rates, and its number of past
// steps from their winds (estimation/wind.hpp, choose_time_step and choose_previous_steps).
inline void add_time_step_options(CLI::App& sub, double& threshold, double& min_fraction,
                                  double& max_ms, int& max_steps) {
  sub.add_option("--dt-threshold", threshold,
                 "the decay ratio the chosen dt keeps on every layer that matters")
      ->check(finite_in(0.01, 0.99));
  sub.add_option("--dt-min-fraction", min_fraction,
                 "the Cn2 fraction from which a layer matters to the chosen dt")
      ->check(finite_in(0, 1));
  sub.add_option("--dt-max-ms", max_ms, "the longest dt chosen, ms")->check(finite_in(1, 10000));
  sub.add_option("--dt-max-steps", max_steps,
                 "the most past steps chosen (at j dt / N; 0: the configuration's number)")
      ->check(CLI::Range(0, 16));
}

// Prints a JSON document on standard output (the --json summaries), with the version and the
// commit of the build, and with `common`, the resolved configuration it loaded
// (resolved_config: YAML text that tomo takes back as a configuration file).
void print_json(const nlohmann::json& j);
void print_json(const nlohmann::json& j, const CommonOptions& common);

// The p-quantile (0 <= p <= 1) of `v`, linearly interpolated between order statistics.
double percentile(std::vector<double> v, double p);

// {"median", "p99", "p999", "max"} of latencies.
nlohmann::json latency_summary(const std::vector<double>& latency);

}  // namespace tomo::cli
