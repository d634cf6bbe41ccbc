// tomo reconstruct: replays a slope file (docs/file-formats.md; tomo simulate writes them, and
// so may any program) through the real-time reconstructor, frame by frame, with tomo run's
// options, and writes a FITS file of what comes out: the science-direction OPD of every frame
// (SCIENCE_OPD, frames x directions x nodes, float32, metres), a status table of every frame
// (STATUS: solver end, iterations, time offsets used, non-finite and flagged subapertures,
// latency) and, with --layers-every K, the reconstructed layers of every K-th frame (LAYERS).
//
// NaN slopes are handled as the C interface handles them: the subaperture is left out of
// that frame. The slope file is checked against the configuration before anything is
// written (slope count, layout, type, truncation: tomo refuses it naming both sides), and a
// failure on the way leaves no output file.
//
// When the slope file holds the true science OPD (tomo simulate --truth), the summary gives
// the error against it as tomo run does (piston-removed rms over the pupil, every
// --accuracy-every frames from --burn-in on): on tomo simulate's file of tomo run's telemetry
// length the two agree.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include "io/telemetry_files.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"
#include "tools/tomo/study.hpp"

namespace tomo::cli {
namespace {

struct ReconstructOptions {
  CommonOptions common;
  ReconstructorFlags rec;
  std::string slopes, out;
  std::int64_t frames = 0;  // the first frames of the file only (0: all)
  int layers_every = 0;
  int burn_in = 400;
  int accuracy_every = 20;
};

template <class T>
nlohmann::json replay(const ReconstructOptions& o, const SystemGeometry& g, io::SlopeFile& in,
                      io::FitsWriter& w, const io::Provenance& p) {
  Reconstructor<T> rec(g, o.rec.options());
  const std::int64_t frames = o.frames > 0 ? std::min(o.frames, in.frames()) : in.frames();
  const Grid& nodes = rec.science_nodes();
  const auto n_sci = Index(rec.n_science());
  const int opd_hdu =
      w.begin_image("SCIENCE_OPD", io::Pixel::kFloat32, {nodes.size(), n_sci, frames});
  w.key("BUNIT", "m", "reconstructed optical path difference");
  w.key("NSCI", std::int64_t(n_sci), "science directions (extension SCIENCE)");
  io::write_grid_keys(w, nodes);
  w.key("SLOPES", o.slopes, "the slope file replayed");
  w.key("ITER", o.rec.iterations, "PCG iterations per frame");
  w.key("WARMSTRT", o.rec.warm, "warm start");
  w.key("PRECOND", o.rec.preconditioner, "preconditioner");
  w.key("PRECISIO", o.rec.precision, "arithmetic of the reconstructor");
  io::write_provenance_keys(w, p);
  w.comment("Frame k, direction d: the reconstructed aperture-plane OPD on the NX x NY nodes");
  w.comment("(row-major, x fastest) at (X0_M + i DX_M, Y0_M + j DX_M).");
  const int status_hdu = w.begin_table("STATUS",
                                       {{"FRAME", "1K", ""},
                                        {"SOLVER", "16A", ""},
                                        {"ITER", "1J", ""},
                                        {"OFFSETS", "1J", ""},
                                        {"NONFINIT", "1J", ""},
                                        {"FLAGGED", "1J", ""},
                                        {"LATENCY", "1D", "ms"},
                                        {"OUTLIERS", "1J", ""},
                                        {"HELD", "1J", ""}},
                                       frames);
  w.comment("Per frame: the solver's end (converged, iteration_limit, ...), PCG iterations,");
  w.comment("time offsets whose frame was in the history, subapertures left out for a");
  w.comment("non-finite slope and flagged ones, the reconstruct() latency in ms, the");
  w.comment("subapertures rejected as outliers, and whether the frame was held (none kept:");
  w.comment("not solved, the previous solution held).");
  int layer_hdu = -1;
  const std::int64_t layer_rows =
      o.layers_every > 0 ? (frames + o.layers_every - 1) / o.layers_every : 0;
  if (o.layers_every > 0) {
    layer_hdu = w.begin_image("LAYERS", io::Pixel::kFloat32, {g.n_unknowns(), layer_rows});
    w.key("BUNIT", "m", "reconstructed layers");
    w.key("EVERY", o.layers_every, "row r holds frame r * EVERY");
  }

  std::vector<float> s32(std::size_t(g.n_slopes()));
  Vec<T> slopes(g.n_slopes());
  std::vector<float> out(std::size_t(nodes.size()));
  // The latencies for the summary: every frame's up to kLatencySample frames, then a uniform
  // sample of them (reservoir sampling, fixed seed), so that memory does not grow with the
  // file; the maximum is exact.
  constexpr std::int64_t kLatencySample = 1 << 16;
  std::vector<double> latency;
  latency.reserve(std::size_t(std::min(frames, kLatencySample)));
  std::mt19937_64 pick(1);
  double max_ms = 0;
  std::int64_t not_ok = 0, nonfinite = 0, flagged = 0, outliers = 0, held = 0;
  // The error against the truth, as tomo run's accuracy pass measures it.
  const PupilMetric metric(g, nodes);
  std::vector<double> truth(std::size_t(in.has_truth() ? n_sci * nodes.size() : 0));
  Eigen::VectorXd t_d(nodes.size());
  const int first_eval = std::max(g.offsets_frames().back() + 10, o.burn_in);
  double err2 = 0;
  int evaluated = 0;
  Progress progress("tomo reconstruct", frames, o.common.quiet);
  for (std::int64_t k = 0; k < frames; ++k) {
    in.read_frame(k, s32.data());
    for (Index i = 0; i < slopes.size(); ++i) slopes[i] = T(s32[std::size_t(i)]);
    const auto t0 = std::chrono::steady_clock::now();
    const FrameStatus st = rec.reconstruct(slopes);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    max_ms = std::max(max_ms, ms);
    if (k < kLatencySample) {
      latency.push_back(ms);
    } else if (const std::uint64_t r = pick() % std::uint64_t(k + 1); r < kLatencySample) {
      latency[std::size_t(r)] = ms;
    }
    not_ok += st.ok() ? 0 : 1;
    nonfinite += st.nonfinite_subapertures;
    flagged += st.flagged_subapertures;
    outliers += st.outlier_subapertures;
    held += st.held ? 1 : 0;
    w.select(opd_hdu);
    for (int d = 0; d < rec.n_science(); ++d) {
      const Vec<T>& sci = rec.science(d);
      for (Index i = 0; i < sci.size(); ++i) out[std::size_t(i)] = float(sci[i]);
      w.write(out.data(), Index(out.size()));
    }
    w.select(status_hdu);
    const std::int64_t frame = std::int64_t(st.frame);
    const std::int32_t iter = st.iterations, offsets = st.offsets_used,
                       nf = st.nonfinite_subapertures, fl = st.flagged_subapertures,
                       ol = st.outlier_subapertures;
    const std::int32_t hd = st.held ? 1 : 0;
    w.write_column(0, k, &frame, 1);
    w.write_column(1, k, std::vector<std::string>{to_string(st.solver)});
    w.write_column(2, k, &iter, 1);
    w.write_column(3, k, &offsets, 1);
    w.write_column(4, k, &nf, 1);
    w.write_column(5, k, &fl, 1);
    w.write_column(6, k, &ms, 1);
    w.write_column(7, k, &ol, 1);
    w.write_column(8, k, &hd, 1);
    if (layer_hdu >= 0 && k % o.layers_every == 0) {
      w.select(layer_hdu);
      std::vector<float> x(rec.layers().data(), rec.layers().data() + rec.layers().size());
      w.write(x.data(), Index(x.size()));
    }
    if (in.has_truth() && k >= first_eval && (k - first_eval) % o.accuracy_every == 0) {
      in.read_truth(k, truth.data());
      for (int d = 0; d < rec.n_science(); ++d) {
        for (Index i = 0; i < t_d.size(); ++i) t_d[i] = truth[std::size_t(d * nodes.size() + i)];
        const double e = metric.rms_nm_diff(rec.science(d), t_d);
        err2 += e * e;
        ++evaluated;
      }
    }
    progress.update(k + 1);
  }
  progress.finish();
  io::write_science_table(w, g.science());
  if (layer_hdu >= 0) io::write_layer_grid_table(w, g);
  io::write_config_extension(w, p);

  nlohmann::json j;
  j["frames"] = frames;
  j["frames_not_ok"] = not_ok;
  j["nonfinite_subapertures"] = nonfinite;
  j["flagged_subapertures"] = flagged;
  j["outlier_subapertures"] = outliers;
  j["frames_held"] = held;
  j["latency_ms"] = latency.empty() ? nlohmann::json() : latency_summary(latency);
  if (!latency.empty()) j["latency_ms"]["max"] = max_ms;
  j["layers_written"] = layer_rows;
  j["slope_order"] = in.order();
  j["error_vs_truth_nm"] =
      evaluated > 0 ? nlohmann::json(std::sqrt(err2 / evaluated)) : nlohmann::json();
  j["accuracy_evaluations"] = evaluated;
  return j;
}

int run_reconstruct(const ReconstructOptions& o) {
  (void)o.rec.options();  // refused before any file is opened
  const Configuration c = o.common.load_all();
  const SystemGeometry& g = c.geometry;
  io::SlopeFile in(o.slopes, g);  // checked against the configuration before any output
  const io::Provenance p{"tomo reconstruct", g.name(), o.common.resolved};
  const auto t0 = std::chrono::steady_clock::now();
  io::FitsWriter w(o.out);
  nlohmann::json j =
      o.rec.precision == "double" ? replay<double>(o, g, in, w, p) : replay<float>(o, g, in, w, p);
  w.commit();
  j["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  j["config"] = g.name();
  j["slopes"] = o.slopes;
  j["out"] = o.out;
  j["n_slopes"] = g.n_slopes();
  j["time_offsets_frames"] = g.offsets_frames();
  j["frame_budget_ms"] = 1e3 / g.frame_rate_hz();
  o.rec.describe(j, g);
  const int status = j["frames_not_ok"].get<std::int64_t>() > 0 ? kExitFramesFailed : 0;
  if (status != 0)
    std::fprintf(stderr,
                 "tomo reconstruct: %lld of %lld frame(s) failed (a solution not finite, not "
                 "plausible or from a broken-down solve; the previous one was kept)\n",
                 static_cast<long long>(j["frames_not_ok"].get<std::int64_t>()),
                 static_cast<long long>(j["frames"].get<std::int64_t>()));
  if (o.common.json) {
    print_json(j, o.common);
    return status;
  }
  std::printf("%s: %lld frames of %s reconstructed into %s (%.1f s)\n", g.name().c_str(),
              static_cast<long long>(j["frames"].get<std::int64_t>()), o.slopes.c_str(),
              o.out.c_str(), j["seconds"].get<double>());
  if (!j["latency_ms"].is_null())
    std::printf("latency [ms]: median %.3f  p99 %.3f  max %.3f  (budget %.3f)\n",
                j["latency_ms"]["median"].get<double>(), j["latency_ms"]["p99"].get<double>(),
                j["latency_ms"]["max"].get<double>(), 1e3 / g.frame_rate_hz());
  if (!j["error_vs_truth_nm"].is_null())
    std::printf("science error vs the file's truth: %.1f nm\n",
                j["error_vs_truth_nm"].get<double>());
  std::printf("frames held %lld; subapertures rejected as outliers %lld, non-finite %lld, "
              "flagged %lld\n",
              static_cast<long long>(j["frames_held"].get<std::int64_t>()),
              static_cast<long long>(j["outlier_subapertures"].get<std::int64_t>()),
              static_cast<long long>(j["nonfinite_subapertures"].get<std::int64_t>()),
              static_cast<long long>(j["flagged_subapertures"].get<std::int64_t>()));
  return status;
}

void add_reconstruct(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<ReconstructOptions>();
  CLI::App* sub = app.add_subcommand(
      "reconstruct", "replay a FITS slope file through the real-time reconstructor");
  o->common.add_to(*sub);
  sub->add_option("--slopes", o->slopes, "the slope file (FITS, docs/file-formats.md)")->required();
  sub->add_option("--out", o->out, "the FITS file to write")->required();
  o->rec.add_to(*sub);
  sub->add_option("--frames", o->frames, "replay the first N frames of the file only (0: all)")
      ->check(count_in(0, kMaxFrames));
  sub->add_option("--layers-every", o->layers_every,
                  "write the reconstructed layers of every K-th frame (0: none)")
      ->check(CLI::Range(0, 1000000000));
  sub->add_option("--burn-in", o->burn_in, "frames before the error against the truth is measured")
      ->check(count_in(0, kMaxFrames));
  sub->add_option("--accuracy-every", o->accuracy_every, "frames between truth evaluations")
      ->check(count_in(1, kMaxFrames));
  sub->callback([o, &exit_code] { exit_code = run_reconstruct(*o); });
}
const bool registered = register_subcommand(&add_reconstruct);

}  // namespace
}  // namespace tomo::cli
