// tomo run: the real-time reconstructor on frozen-flow telemetry, frame after frame, with the
// latency distribution, the allocations per frame and the accuracy against the converged
// solution.
//
// The telemetry is simulated once for --burn-in + --telemetry-frames frames (default 400 +
// 200) and replayed cyclically: the latency does not depend on the data (a fixed iteration
// count), and the accuracy is measured on the simulated frames after the burn-in, in a
// separate pass after the timed one.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <numeric>

#include "core/config.hpp"
#include "engine/pcg_solver.hpp"
#include "engine/reconstructor.hpp"
#include "operators/normal_operator.hpp"
#include "preconditioners/preconditioner.hpp"
#include "tools/alloc_counter/alloc_counter.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"
#include "tools/tomo/run_estimate.hpp"
#include "tools/tomo/study.hpp"

namespace tomo::cli {
namespace {

struct RunOptions {
  CommonOptions common;
  ReconstructorFlags rec;
  int frames = 2000;
  int telemetry_frames = 200;
  int accuracy_every = 20;  // converged reference every this many frames of the first pass
  int burn_in = 400;        // simulated frames before the first accuracy evaluation
  std::uint64_t seed = 1;
  int sim_oversampling = 2;
  bool estimate = false;  // the estimator thread and a wind change instead (run_estimate.hpp)
  EstimateRunOptions est;
};

int run_with_estimator(const RunOptions& o) {
  const ReconstructorOptions ro = o.rec.options();
  if (o.rec.precision != "float")
    throw ConfigError("--precision", o.rec.precision,
                      "float with --estimate (the estimator thread of the C interface's)");
  const Configuration config = o.common.load_all();
  EstimateRunOptions eo = o.est;
  eo.seed = o.seed;
  eo.sim_oversampling = o.sim_oversampling;
  eo.quiet = o.common.quiet;
  nlohmann::json j = run_estimate(config, ro, eo);
  const SystemGeometry& g = config.geometry;
  j["config"] = g.name();
  j["frames"] = eo.frames;
  o.rec.describe(j, g);
  if (o.common.json) {
    print_json(j, o.common);
    return j["frames_failed"].get<int>() > 0 ? kExitFramesFailed : 0;
  }
  std::printf("%s: %d frames, the winds turn by %g deg and scale by %g before frame %d\n",
              g.name().c_str(), eo.frames, eo.change_deg, eo.change_factor, eo.change_frame);
  std::printf("estimator: windows of %d frames, %llu consumed, %llu dropped, %llu updates "
              "applied\n",
              j["window_frames"].get<int>(),
              static_cast<unsigned long long>(j["consumed_frames"].get<std::uint64_t>()),
              static_cast<unsigned long long>(j["dropped_frames"].get<std::uint64_t>()),
              static_cast<unsigned long long>(j["applied"].get<std::uint64_t>()));
  for (const auto& w : j["windows"])
    std::printf("  window ending at frame %5llu: largest wind error %.2f m/s\n",
                static_cast<unsigned long long>(w["last_frame"].get<std::uint64_t>()),
                w["max_wind_error_ms"].get<double>());
  auto frames = [](const nlohmann::json& v) {
    return v.is_null() ? std::string("never") : std::to_string(v.get<int>()) + " frames";
  };
  std::printf("winds within 2 m/s of the new truth: %s after the change\n",
              frames(j["frames_to_winds_within_2ms"]).c_str());
  std::printf("science error: %.1f nm before the change; back within 10%%: %s after it; "
              "at the end %.1f nm (without the estimator %.1f nm)\n",
              j["error_nm_before_change"].get<double>(),
              frames(j["frames_to_error_within_10pct"]).c_str(),
              j["error_nm_end"]["with_estimator"].get<double>(),
              j["error_nm_end"]["without_estimator"].get<double>());
  std::printf("frame median %.3f ms with the estimator, %.3f ms without (ratio %.3f)\n",
              j["latency_median_ms"]["with_estimator"].get<double>(),
              j["latency_median_ms"]["without_estimator"].get<double>(),
              j["latency_ratio"].get<double>());
  return j["frames_failed"].get<int>() > 0 ? kExitFramesFailed : 0;
}

// Median latency (ms) of `n` frames of a reconstructor (frames first, first + 1, ..., cycling
// through `frames`), and every latency in `all`.
// The progress of the whole run, frame by frame (outside the timed part of each frame).
struct Ticker {
  Progress& progress;
  std::int64_t done = 0;
  void tick() { progress.update(++done); }
};

template <class T>
double time_frames(Reconstructor<T>& rec, const std::vector<Vec<T>>& frames, int n,
                   std::vector<double>* all, std::size_t* allocations, Ticker& ticker,
                   int first = 0) {
  std::vector<double> lat;
  lat.reserve(std::size_t(n));
  const std::size_t a0 = allocation_count();
  for (int k = 0; k < n; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    rec.reconstruct(frames[std::size_t(first + k) % frames.size()]);
    lat.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ticker.tick();
  }
  if (allocations != nullptr) *allocations = allocation_count() - a0;
  const double median = percentile(lat, 0.5);
  if (all != nullptr) *all = std::move(lat);
  return median;
}

template <class T>
nlohmann::json run_frames(const RunOptions& o, const SystemGeometry& g, const Telemetry& tel) {
  const ReconstructorOptions ro = o.rec.options();
  std::vector<Vec<T>> frames;
  for (const auto& s : tel.slopes) frames.push_back(s.template cast<T>());
  nlohmann::json j;
  const int chunked = std::min(o.frames, 200);
  Progress progress("tomo run: frames", std::int64_t(o.frames) + 2 * chunked + int(frames.size()),
                    o.common.quiet);
  Ticker ticker{progress};

  // 1. Latency: nothing but reconstruct() in the loop. The first frames (threads starting,
  //    caches) are run before the timed ones and before the allocation count.
  const auto t_build = std::chrono::steady_clock::now();
  Reconstructor<T> rec(g, ro);
  j["build_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_build).count();
  const int warm_up = std::min(10, int(frames.size()));
  for (int k = 0; k < warm_up; ++k) rec.reconstruct(frames[std::size_t(k)]);
  std::vector<double> latency;
  std::size_t allocations = 0;
  time_frames(rec, frames, o.frames, &latency, &allocations, ticker);
  j["latency_ms"] = latency_summary(latency);
  j["latency_ms"]["mean"] =
      std::accumulate(latency.begin(), latency.end(), 0.0) / double(latency.size());
  j["allocations_per_frame"] = double(allocations) / o.frames;

  // 2. One iteration's cost: the same frames with 4 more iterations each, the two
  //    reconstructors taking turns in chunks of 10 frames, so that a slow spell of the machine
  //    weighs on both medians alike.
  {
    ReconstructorOptions more = ro;
    more.iterations = ro.iterations + 4;
    Reconstructor<T> base(g, ro), plus(g, more);
    const int n = chunked, chunk = 10;
    std::vector<double> t0, t1, lat;
    for (int k = 0; k < n; k += chunk) {
      const int m = std::min(chunk, n - k);
      time_frames(base, frames, m, &lat, nullptr, ticker, k);
      t0.insert(t0.end(), lat.begin(), lat.end());
      time_frames(plus, frames, m, &lat, nullptr, ticker, k);
      t1.insert(t1.end(), lat.begin(), lat.end());
    }
    j["iteration_ms"] = (percentile(t1, 0.5) - percentile(t0, 0.5)) / 4.0;
  }

  // 3. Accuracy, on a fresh reconstructor over the simulated frames (its outputs are those of
  //    the timed run: same inputs, same threads): against the converged solution (double,
  //    FDPCG to 1e-6, warm-started from the previous reference) and against the truth.
  Reconstructor<T> acc(g, ro);
  const NormalOperator<double> a(g, o.rec.threads);
  const Preconditioner<double> fd(g, a, {.threads = o.rec.threads});
  std::vector<RayTrace<double>> rays;
  for (const Direction& d : g.science()) rays.emplace_back(g, tel.nodes, GuideStar{d}, 0.0);
  const PupilMetric metric(g, tel.nodes);
  PcgWorkspace<double> ws(a.cols());
  Eigen::VectorXd x_ref = Eigen::VectorXd::Zero(a.cols()), b(a.cols()), p(tel.nodes.size());
  // The warm-started solver reaches its steady state over a few hundred frames
  // (docs/solver.md): the accuracy is evaluated after the burn-in only.
  const int first = std::max(g.offsets_frames().back() + 10, o.burn_in);
  double err2 = 0, ref2 = 0, rt_truth2 = 0, conv_truth2 = 0;
  int evaluated = 0;
  std::int64_t failed = 0, held = 0, outliers = 0, nonfinite = 0;
  for (int k = 0; k < int(frames.size()); ++k) {
    const FrameStatus st = acc.reconstruct(frames[std::size_t(k)]);
    failed += st.ok() ? 0 : 1;
    held += st.held ? 1 : 0;
    outliers += st.outlier_subapertures;
    nonfinite += st.nonfinite_subapertures;
    ticker.tick();
    if (k < first || (k - first) % o.accuracy_every != 0) continue;
    a.rhs(stacked_slopes(g, tel, k), b);
    PcgOptions po;
    po.rel_tolerance = 1e-6;
    po.max_iterations = 3000;
    solve_pcg(a, fd, b, x_ref, ws, po);
    for (int d = 0; d < int(rays.size()); ++d) {
      rays[d].apply(x_ref, p);
      const double e = metric.rms_nm_diff(acc.science(d), p), r = metric.rms_nm(p);
      const double et = metric.rms_nm_diff(acc.science(d), tel.science[k][d]);
      const double ct = metric.rms_nm_diff(p, tel.science[k][d]);
      err2 += e * e;
      ref2 += r * r;
      rt_truth2 += et * et;
      conv_truth2 += ct * ct;
      ++evaluated;
    }
  }
  const double m = std::max(1, evaluated);
  j["error_rel_converged"] = ref2 > 0 ? std::sqrt(err2 / ref2) : 0.0;
  j["error_vs_truth_nm"] = {{"realtime", std::sqrt(rt_truth2 / m)},
                            {"converged", std::sqrt(conv_truth2 / m)}};
  j["accuracy_evaluations"] = evaluated;
  // What the accuracy pass's reconstructor reported over the whole telemetry.
  j["frames_failed"] = failed;
  j["frames_held"] = held;
  j["outlier_subapertures"] = outliers;
  j["nonfinite_subapertures"] = nonfinite;
  j["frames"] = o.frames;
  progress.finish();
  return j;
}

int run_run(const RunOptions& o) {
  if (o.estimate) return run_with_estimator(o);
  (void)o.rec.options();  // refused before the telemetry is simulated
  const Configuration config = o.common.load_all();
  const SystemGeometry& g = config.geometry;
  // The telemetry is held in memory (double slopes and truth, and the frames in the
  // reconstructor's precision): refused, naming the counts, beyond half the machine's memory.
  const std::int64_t n_tel64 =
      std::max<std::int64_t>(o.telemetry_frames,
                             std::int64_t(g.offsets_frames().back()) + 11 + o.accuracy_every) +
      o.burn_in;
  const Index nodes = g.wfs()[0].nodes(g.oversampling()).size();
  const double bytes = double(n_tel64) * (double(g.n_slopes()) * 12.0 +
                                          double(g.science().size()) * double(nodes) * 8.0);
  if (bytes > double(physical_memory_bytes()) / 2)
    throw ConfigError("--telemetry-frames, --burn-in",
                      std::to_string(o.telemetry_frames) + " and " + std::to_string(o.burn_in) +
                          " (" + std::to_string(n_tel64) + " frames, " +
                          format_number(bytes / double(1 << 30)) + " GiB of telemetry)",
                      "telemetry that fits in half the machine's memory (" +
                          format_number(double(physical_memory_bytes()) / double(1 << 30)) +
                          " GiB)");
  const int n_tel = int(n_tel64);
  const Telemetry tel(config, n_tel, o.seed, o.sim_oversampling);
  nlohmann::json j =
      o.rec.precision == "double" ? run_frames<double>(o, g, tel) : run_frames<float>(o, g, tel);
  j["config"] = g.name();
  j["n_unknowns"] = g.n_unknowns();
  j["n_slopes"] = g.n_slopes();
  j["time_offsets_frames"] = g.offsets_frames();
  o.rec.describe(j, g);
  j["telemetry_frames"] = n_tel;
  j["frame_budget_ms"] = 1e3 / g.frame_rate_hz();
  // The median frame against the budget (over 1: it does not fit).
  j["budget_ratio"] = j["latency_ms"]["median"].get<double>() / j["frame_budget_ms"].get<double>();
  j["fits_budget"] = j["budget_ratio"].get<double>() <= 1.0;
  const std::int64_t failed = j["frames_failed"].get<std::int64_t>();
  const int status = failed > 0 ? kExitFramesFailed : 0;
  if (failed > 0)
    std::fprintf(stderr,
                 "tomo run: %lld of %d frame(s) failed (a solution not finite, not plausible or "
                 "from a broken-down solve; the previous one was kept)\n",
                 static_cast<long long>(failed), n_tel);
  if (o.common.json) {
    print_json(j, o.common);
    return status;
  }
  const auto& l = j["latency_ms"];
  std::printf("%s: %td unknowns, %td slopes per frame, offsets", g.name().c_str(), g.n_unknowns(),
              g.n_slopes());
  for (int f : g.offsets_frames()) std::printf(" %d", f);
  std::printf(" frames\n%s, %d thread(s), %s preconditioner%s, %s warm start, "
              "%d iterations/frame\n",
              o.rec.precision.c_str(), j["threads"].get<int>(), o.rec.preconditioner.c_str(),
              o.rec.fd_in_float && o.rec.precision == "double" ? " (in float)" : "",
              o.rec.warm.c_str(), o.rec.iterations);
  std::printf("latency over %d frames [ms]: median %.3f  p99 %.3f  p99.9 %.3f  max %.3f"
              "  (budget %.3f)\n",
              o.frames, l["median"].get<double>(), l["p99"].get<double>(), l["p999"].get<double>(),
              l["max"].get<double>(), 1e3 / g.frame_rate_hz());
  std::printf("frame budget %.3f ms (%g Hz): the median frame is %.2fx it, %s\n",
              j["frame_budget_ms"].get<double>(), g.frame_rate_hz(),
              j["budget_ratio"].get<double>(),
              j["fits_budget"].get<bool>() ? "it fits" : "it does not fit");
  std::printf("one iteration: %.3f ms; allocations per frame: %g\n",
              j["iteration_ms"].get<double>(), j["allocations_per_frame"].get<double>());
  std::printf("science error vs converged: %.1f %%; vs truth %.1f nm (converged %.1f nm)\n",
              100 * j["error_rel_converged"].get<double>(),
              j["error_vs_truth_nm"]["realtime"].get<double>(),
              j["error_vs_truth_nm"]["converged"].get<double>());
  std::printf("frames failed %lld, held %lld; subapertures rejected as outliers %lld, "
              "non-finite %lld\n",
              static_cast<long long>(failed),
              static_cast<long long>(j["frames_held"].get<std::int64_t>()),
              static_cast<long long>(j["outlier_subapertures"].get<std::int64_t>()),
              static_cast<long long>(j["nonfinite_subapertures"].get<std::int64_t>()));
  return status;
}

void add_run(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<RunOptions>();
  CLI::App* sub =
      app.add_subcommand("run", "run the real-time reconstructor on simulated telemetry");
  o->common.add_to(*sub);
  sub->add_option("--frames", o->frames, "frames to reconstruct")->check(count_in(1, 10'000'000));
  sub->add_option("--telemetry-frames", o->telemetry_frames,
                  "frames simulated (replayed cyclically)")
      ->check(count_in(1, 1'000'000));
  o->rec.add_to(*sub);
  sub->add_option("--burn-in", o->burn_in, "simulated frames before the accuracy is evaluated")
      ->check(count_in(0, 1'000'000));
  sub->add_option("--accuracy-every", o->accuracy_every, "frames between converged references")
      ->check(count_in(1, 1'000'000));
  sub->add_option("--seed", o->seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", o->sim_oversampling, "phase samples per subaperture side")
      ->check(count_in(1, sim::kMaxSimOversampling));
  sub->add_flag("--estimate", o->estimate,
                "run the engine's estimator thread beside the reconstructor, on telemetry whose "
                "winds change at --change-frame (--frames in all)");
  sub->add_option("--change-frame", o->est.change_frame,
                  "with --estimate: the frame before which the winds change")
      ->check(count_in(1, 10'000'000));
  sub->add_option("--change-deg", o->est.change_deg,
                  "with --estimate: the angle every layer's wind turns by");
  sub->add_option("--change-factor", o->est.change_factor,
                  "with --estimate: the factor every layer's wind speed is multiplied by");
  sub->add_option("--estimate-window-s", o->est.window_s,
                  "with --estimate: the estimator's window, s")
      ->check(positive_number());
  sub->add_option("--estimate-feed-every", o->est.feed_every,
                  "with --estimate: one frame in this many goes to the estimator")
      ->check(count_in(1, 1'000'000));
  sub->add_option("--estimate-delays-ms", o->est.delays_ms,
                  "with --estimate: the layer correlation's delays, ms (comma-separated)")
      ->delimiter(',')
      ->check(positive_number());
  CLI::Option* frames = sub->get_option("--frames");
  sub->callback([o, frames, &exit_code] {
    // --estimate's own default: 4000 frames (EstimateRunOptions), unless --frames is given.
    if (o->estimate && frames->count() > 0) o->est.frames = o->frames;
    exit_code = run_run(*o);
  });
}
const bool registered = register_subcommand(&add_run);

}  // namespace
}  // namespace tomo::cli
