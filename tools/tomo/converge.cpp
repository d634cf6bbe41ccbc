// tomo converge: convergence of CG, Jacobi-PCG and FDPCG on frozen-flow telemetry, from a
// cold start and warm-started frame after frame (previous solution, or advected by the wind).
//
// Errors are piston-removed rms (nm) of the science-direction phase over the pupil, against
// the true phase and against the converged solution, combined in quadrature over the science
// directions and the evaluated frames. "Within 1%" means error_vs_truth <= 1.01 times that of
// the converged solution.
//   cold:     iterations from x0 = 0 until within 1% (on a few frames in steady state);
//   previous, advected: the smallest fixed count per frame that stays within 1% in steady
//             state, the reconstructor running frame after frame in float;
//   transient (--transient-frames N): the real-time reconstructor (float, previous-solution
//             start) over 2N frames, once from a cold start, and once on a model whose winds
//             are --update-wind-ms slower than the telemetry's until a wind update at frame N
//             (update_wind, at a frame boundary) sets them right; frames_to_1pct, for the start
//             and for the update, is the number of frames from frame 0 (N) to the first
//             evaluated frame from which the error over every window of --transient-window
//             evaluated frames stays within 1% of the converged one's. Both runs start
//             --transient-lead frames into the telemetry, where a third, uninterrupted run
//             (the right model, cold at the telemetry's first frame) has been running that
//             long: frames_to_1pct_uninterrupted is the same test against its error on the
//             same frames. Its frame-to-frame scatter is the runs' own, so the test resolves
//             the transient where the converged reference's scatter of 5-15% hides it.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>

#include "engine/pcg_solver.hpp"
#include "engine/reconstructor.hpp"
#include "operators/normal_operator.hpp"
#include "preconditioners/preconditioner.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"
#include "tools/tomo/study.hpp"

namespace tomo::cli {
namespace {

struct ConvergeOptions {
  CommonOptions common;
  int frames = 60;      // steady-state frames evaluated by the warm-start runs
  int burn_in = 20;     // frames run before the evaluation starts
  int cold_frames = 4;  // frames of the cold-start study
  int cold_iterations = 40;
  int warm_max_fd = 6;
  int warm_max_other = 16;
  double tolerance = 1e-6;  // relative residual of the converged solution
  std::uint64_t seed = 1;
  int sim_oversampling = 4;
  int threads = 0;
  std::vector<std::string> preconditioners = {to_string(PreconditionerKind::kFourier),
                                              to_string(PreconditionerKind::kJacobi),
                                              to_string(PreconditionerKind::kIdentity)};
  int coarse_spacing = ReconstructorOptions{}.coarse_spacing;
  std::vector<int> coarse_layer_spacings;  // empty: coarse_spacing on every layer
  int transient_frames = 0;                // 0: no transient study
  int transient_every = 10;                // evaluated frames of the transient study
  int transient_window = 5;                // evaluated frames combined in the 1% test
  int transient_lead = -1;       // frames of the uninterrupted run before the others (-1: 2 N)
  int transient_iterations = 0;  // 0: the warm study's count for the previous start, else 2
  int start_iterations = 0;      // the transient's start frames (ReconstructorOptions)
  std::string start_preconditioner;
  double update_wind_ms = 5.0;
  std::string out_dir;
};

// Accumulates squared errors against truth and against the converged solution.
struct ErrorSum {
  double truth2 = 0, conv2 = 0, ref2 = 0;
  int n = 0;
  void add(double e_truth, double e_conv, double e_ref) {
    truth2 += e_truth * e_truth;
    conv2 += e_conv * e_conv;
    ref2 += e_ref * e_ref;
    ++n;
  }
  [[nodiscard]] double truth() const { return std::sqrt(truth2 / n); }
  [[nodiscard]] double conv() const { return std::sqrt(conv2 / n); }
  [[nodiscard]] double ref() const { return std::sqrt(ref2 / n); }  // converged vs truth
};

int run_converge(const ConvergeOptions& o) {
  const Configuration config = o.common.load_all();
  const SystemGeometry& g = config.geometry;
  const int depth = g.offsets_frames().back();
  const int first = depth + o.burn_in;
  const int total = first + o.frames;
  if (o.transient_frames > 0 && o.transient_frames <= depth)
    throw ConfigError("--transient-frames", std::to_string(o.transient_frames),
                      "0 (none) or more than the history's depth, " + std::to_string(depth) +
                          " frames (earlier frames solve another system and are not evaluated)");
  const int n_tr = o.transient_frames;
  const int lead = n_tr > 0 ? (o.transient_lead >= 0 ? o.transient_lead : 2 * n_tr) : 0;
  const Telemetry tel(config, std::max(total, lead + 2 * n_tr), o.seed, o.sim_oversampling);
  const PupilMetric metric(g, tel.nodes);
  const int n_sci = int(g.science().size());

  // Converged solutions (double, FDPCG to the tolerance, warm-started from the previous
  // frame's converged solution) for the evaluated frames only: the burn-in frames serve the
  // warm-started reconstructor, which needs a few hundred frames to reach its steady state.
  const auto t0 = std::chrono::steady_clock::now();
  const NormalOperator<double> a(g, o.threads);
  const Preconditioner<double> fd(g, a, {.threads = o.threads});
  std::vector<RayTrace<double>> rays;
  for (const Direction& d : g.science()) rays.emplace_back(g, tel.nodes, GuideStar{d}, 0.0);
  std::vector<std::vector<Eigen::VectorXd>> conv(total);  // science phase of x_conv
  std::vector<Eigen::VectorXd> rhs(total);
  PcgWorkspace<double> ws(a.cols());
  Eigen::VectorXd x = Eigen::VectorXd::Zero(a.cols());
  int conv_iterations = 0;
  for (int k = first; k < total; ++k) {
    rhs[k].resize(a.cols());
    a.rhs(stacked_slopes(g, tel, k), rhs[k]);
    PcgOptions po;
    po.rel_tolerance = o.tolerance;
    po.max_iterations = 2000;
    conv_iterations += solve_pcg(a, fd, rhs[k], x, ws, po).iterations;
    for (int s = 0; s < n_sci; ++s) {
      Eigen::VectorXd p(tel.nodes.size());
      rays[s].apply(x, p);
      conv[k].push_back(std::move(p));
    }
  }
  const double conv_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  nlohmann::json j;
  j["config"] = g.name();
  j["n_unknowns"] = g.n_unknowns();
  j["time_offsets_frames"] = g.offsets_frames();
  j["frames_evaluated"] = o.frames;
  // fd-coarse's coarse spacings, per layer (what was asked; every layer alike when one).
  j["coarse_layer_spacings"] = o.coarse_layer_spacings.empty()
                                   ? std::vector<int>(std::size_t(g.n_layers()), o.coarse_spacing)
                                   : o.coarse_layer_spacings;
  j["converged"] = {{"rel_tolerance", o.tolerance},
                    {"mean_iterations_warm", double(conv_iterations) / o.frames},
                    {"seconds", conv_s}};

  // Converged error against truth over the evaluated frames (the 1% reference).
  ErrorSum reference;
  for (int k = first; k < total; ++k)
    for (int s = 0; s < n_sci; ++s)
      reference.add(metric.rms_nm_diff(conv[k][s], tel.science[k][s]), 0.0, 0.0);
  j["converged_error_nm"] = reference.truth();
  j["uncorrected_nm"] = [&] {
    ErrorSum u;
    for (int k = first; k < total; ++k)
      for (int s = 0; s < n_sci; ++s) u.add(metric.rms_nm(tel.science[k][s]), 0, 0);
    return u.truth();
  }();
  const double target = 1.01 * reference.truth();
  // The cold-start study's frames, spread over the evaluated ones, and their own converged
  // error: its 1% reference (the mean over all evaluated frames can be a few percent off it).
  auto cold_frame = [&](int c) {
    return first + (o.frames - 1) * c / std::max(1, o.cold_frames - 1);
  };
  ErrorSum cold_reference;
  for (int c = 0; c < o.cold_frames; ++c)
    for (int s = 0; s < n_sci; ++s)
      cold_reference.add(metric.rms_nm_diff(conv[cold_frame(c)][s], tel.science[cold_frame(c)][s]),
                         0.0, 0.0);
  j["cold_converged_error_nm"] = cold_reference.truth();
  const double cold_target = 1.01 * cold_reference.truth();

  std::FILE* cold_csv = nullptr;
  std::FILE* warm_csv = nullptr;
  if (!o.out_dir.empty()) {
    std::filesystem::create_directories(o.out_dir);
    cold_csv = std::fopen((o.out_dir + "/" + g.name() + "_cold.csv").c_str(), "w");
    warm_csv = std::fopen((o.out_dir + "/" + g.name() + "_warm.csv").c_str(), "w");
    if (cold_csv)
      std::fprintf(cold_csv,
                   "preconditioner,iteration,error_nm,error_vs_converged_nm,rel_residual\n");
    if (warm_csv)
      std::fprintf(
          warm_csv,
          "preconditioner,warm_start,iterations_per_frame,error_nm,error_vs_converged_nm\n");
  }

  // The transient study's converged references: FDPCG (double) to the tolerance on every
  // evaluated frame of 0 to 2 n_tr (telemetry frames lead to lead + 2 n_tr), warm-started
  // from the last evaluated frame's solution. Frames whose history is not yet full in the
  // runs (k < depth) solve another system there: not evaluated. The update run's model
  // starts with every layer's wind --update-wind-ms slower along its direction (along x
  // where it is calm), and the update at frame n_tr restores the winds of the telemetry, so
  // that from then on it solves the system of the other two runs.
  std::optional<SystemGeometry> before_update;
  std::vector<double> wind_x, wind_y;
  std::vector<int> tr_frames;                         // evaluated frames
  std::vector<std::vector<Eigen::VectorXd>> tr_conv;  // per evaluated frame, per direction
  std::vector<double> tr_conv2;  // per evaluated frame: converged error^2, summed over directions
  if (n_tr > 0) {
    GeometryConfig c = g.config();
    for (Layer& l : c.layers) {
      wind_x.push_back(l.wind_x_ms);
      wind_y.push_back(l.wind_y_ms);
      const double v = std::hypot(l.wind_x_ms, l.wind_y_ms);
      l.wind_x_ms -= o.update_wind_ms * (v > 0 ? l.wind_x_ms / v : 1.0);
      l.wind_y_ms -= o.update_wind_ms * (v > 0 ? l.wind_y_ms / v : 0.0);
    }
    before_update.emplace(std::move(c), g);
    Eigen::VectorXd xp = Eigen::VectorXd::Zero(a.cols()), bp(a.cols());
    for (int k = depth; k < 2 * n_tr; ++k) {
      if (k % o.transient_every != 0) continue;
      a.rhs(stacked_slopes(g, tel, lead + k), bp);
      PcgOptions po;
      po.rel_tolerance = o.tolerance;
      po.max_iterations = 2000;
      solve_pcg(a, fd, bp, xp, ws, po);
      std::vector<Eigen::VectorXd> phases;
      double e2 = 0;
      for (int si = 0; si < n_sci; ++si) {
        Eigen::VectorXd p(tel.nodes.size());
        rays[si].apply(xp, p);
        const double e = metric.rms_nm_diff(p, tel.science[lead + k][si]);
        e2 += e * e;
        phases.push_back(std::move(p));
      }
      tr_frames.push_back(k);
      tr_conv.push_back(std::move(phases));
      tr_conv2.push_back(e2);
    }
  }
  std::FILE* tr_csv = nullptr;
  if (!o.out_dir.empty() && n_tr > 0) {
    tr_csv = std::fopen((o.out_dir + "/" + g.name() + "_transient.csv").c_str(), "w");
    if (tr_csv)
      std::fprintf(tr_csv, "preconditioner,iterations_per_frame,run,frame,error_nm,"
                           "converged_error_nm,error_vs_converged_nm,uninterrupted_error_nm,"
                           "distance_to_uninterrupted_nm\n");
  }

  // Progress: the cold-start frames and the warm-started runs of every preconditioner.
  std::int64_t cases = 0;
  for (const std::string& name : o.preconditioners)
    cases +=
        o.cold_frames +
        2 * (is_fourier(parse_preconditioner(name).value()) ? o.warm_max_fd : o.warm_max_other) +
        (n_tr > 0 ? 3 : 0);
  Progress progress("tomo converge: solves", cases, o.common.quiet);
  std::int64_t done = 0;
  for (const std::string& name : o.preconditioners) {
    const PreconditionerKind kind = parse_preconditioner(name).value();  // checked by CLI
    nlohmann::json pj;
    // Cold start: error after each iteration from x0 = 0, on a few steady-state frames.
    {
      const Preconditioner<double> m_inv(g, a,
                                         {.kind = kind,
                                          .coarse_spacing = o.coarse_spacing,
                                          .coarse_layer_spacings = o.coarse_layer_spacings,
                                          .threads = o.threads});
      std::vector<ErrorSum> per_it(o.cold_iterations + 1);
      std::vector<double> res(o.cold_iterations + 1, 0.0);
      Eigen::VectorXd p(tel.nodes.size()), ax(a.cols());
      for (int c = 0; c < o.cold_frames; ++c) {
        const int k = cold_frame(c);
        auto record = [&](int it, const Eigen::VectorXd& xi) {
          for (int s = 0; s < n_sci; ++s) {
            rays[s].apply(xi, p);
            per_it[it].add(metric.rms_nm_diff(p, tel.science[k][s]),
                           metric.rms_nm_diff(p, conv[k][s]), 0.0);
          }
          a.apply(xi, ax);
          res[it] += (rhs[k] - ax).squaredNorm() / rhs[k].squaredNorm();
        };
        Eigen::VectorXd xc = Eigen::VectorXd::Zero(a.cols());
        record(0, xc);
        PcgOptions po;
        po.max_iterations = o.cold_iterations;
        solve_pcg(a, m_inv, rhs[k], xc, ws, po, record);
        progress.update(++done);
      }
      nlohmann::json cj;
      int to_1pct = -1;
      for (int it = 0; it <= o.cold_iterations; ++it) {
        cj["error_nm"].push_back(per_it[it].truth());
        cj["error_vs_converged_nm"].push_back(per_it[it].conv());
        const double r = std::sqrt(res[it] / o.cold_frames);
        cj["rel_residual"].push_back(r);
        if (to_1pct < 0 && per_it[it].truth() <= cold_target) to_1pct = it;
        if (cold_csv)
          std::fprintf(cold_csv, "%s,%d,%.6g,%.6g,%.6g\n", name.c_str(), it, per_it[it].truth(),
                       per_it[it].conv(), r);
      }
      cj["iterations_to_1pct"] = to_1pct >= 0 ? nlohmann::json(to_1pct) : nlohmann::json(nullptr);
      pj["cold"] = cj;
    }
    // Warm starts: the real-time reconstructor (float), n iterations per frame.
    for (WarmStart w : {WarmStart::kPrevious, WarmStart::kAdvected}) {
      nlohmann::json wj;
      int to_1pct = -1;
      const int n_max = is_fourier(kind) ? o.warm_max_fd : o.warm_max_other;
      for (int n = 1; n <= n_max; ++n) {
        ReconstructorOptions ro;
        ro.iterations = n;
        ro.warm_start = w;
        ro.preconditioner = kind;
        ro.coarse_spacing = o.coarse_spacing;
        ro.coarse_layer_spacings = o.coarse_layer_spacings;
        ro.threads = o.threads;
        Reconstructor<float> rec(g, ro);
        ErrorSum e;
        for (int k = 0; k < total; ++k) {
          const Vec<float> s = tel.slopes[k].cast<float>();
          rec.reconstruct(s);
          if (k < first) continue;
          for (int si = 0; si < n_sci; ++si)
            e.add(metric.rms_nm_diff(rec.science(si), tel.science[k][si]),
                  metric.rms_nm_diff(rec.science(si), conv[k][si]), 0.0);
        }
        progress.update(++done);
        wj["error_nm"].push_back(e.truth());
        wj["error_vs_converged_nm"].push_back(e.conv());
        if (to_1pct < 0 && e.truth() <= target) to_1pct = n;
        if (warm_csv)
          std::fprintf(warm_csv, "%s,%s,%d,%.6g,%.6g\n", name.c_str(), to_string(w), n, e.truth(),
                       e.conv());
        if (to_1pct > 0 && n >= to_1pct + 1) break;  // the curve past the target is flat
      }
      wj["iterations_to_1pct"] = to_1pct >= 0 ? nlohmann::json(to_1pct) : nlohmann::json(nullptr);
      pj[to_string(w)] = wj;
    }
    // The transient: a cold start on the right model, and a start on the wrong winds that the
    // update at frame n_tr corrects; each from its start (frame 0, frame n_tr) to frame 2 n_tr.
    if (n_tr > 0) {
      int iterations = o.transient_iterations;
      if (iterations == 0) {
        const auto& found = pj[to_string(WarmStart::kPrevious)]["iterations_to_1pct"];
        iterations = found.is_null() ? ReconstructorOptions{}.iterations : found.get<int>();
      }
      ReconstructorOptions ro;
      ro.iterations = iterations;
      ro.preconditioner = kind;
      ro.coarse_spacing = o.coarse_spacing;
      ro.coarse_layer_spacings = o.coarse_layer_spacings;
      ro.threads = o.threads;
      ro.start_iterations = o.start_iterations;
      if (!o.start_preconditioner.empty())
        ro.start_preconditioner = parse_preconditioner(o.start_preconditioner).value();
      nlohmann::json tj;
      tj["start_iterations"] = o.start_iterations;
      tj["start_preconditioner"] = o.start_preconditioner.empty()
                                       ? nlohmann::json(name)
                                       : nlohmann::json(o.start_preconditioner);
      tj["iterations_per_frame"] = iterations;
      tj["update_wind_ms"] = o.update_wind_ms;
      tj["lead_frames"] = lead;
      // One run of the real-time reconstructor: cold at telemetry frame t_cold on `model`, the
      // wind update (if any) in force at frame n_tr; the error^2 over the directions at each
      // evaluated frame from `from` on.
      struct RunErrors {
        std::vector<double> e2;        // per evaluated frame from `from`
        std::vector<double> d2;        // the same against the converged solution
        std::vector<double> w2;        // against the uninterrupted run's (once it has run)
        std::vector<std::size_t> idx;  // its index in tr_frames
      };
      // The uninterrupted run's science phases, per evaluated frame and direction.
      std::vector<std::vector<Eigen::VectorXd>> u_phase(tr_frames.size());
      auto run_transient = [&](const SystemGeometry& model, int t_cold, bool update, int from,
                               bool uninterrupted) {
        Reconstructor<float> rec(model, ro);
        RunErrors r;
        std::size_t next = 0;
        for (int t = t_cold; t < lead + 2 * n_tr; ++t) {
          const int k = t - lead;
          if (update && k == n_tr) rec.update_wind(wind_x, wind_y);  // in force at frame k
          const Vec<float> sk = tel.slopes[t].cast<float>();
          rec.reconstruct(sk);
          while (next < tr_frames.size() && tr_frames[next] < k) ++next;
          if (next >= tr_frames.size() || tr_frames[next] != k || k < from) continue;
          double e2 = 0, d2 = 0, w2 = 0;
          for (int si = 0; si < n_sci; ++si) {
            const double e = metric.rms_nm_diff(rec.science(si), tel.science[t][si]);
            const double d = metric.rms_nm_diff(rec.science(si), tr_conv[next][si]);
            e2 += e * e;
            d2 += d * d;
            if (uninterrupted) {
              u_phase[next].push_back(rec.science(si).template cast<double>());
            } else {
              const double u = metric.rms_nm_diff(rec.science(si), u_phase[next][si]);
              w2 += u * u;
            }
          }
          r.e2.push_back(e2);
          r.d2.push_back(d2);
          r.w2.push_back(w2);
          r.idx.push_back(next);
        }
        progress.update(++done);
        return r;
      };
      // The first evaluated frame from which every window of transient_window evaluated
      // frames is within 1% of the reference (errors in quadrature over its frames and
      // directions), in frames from `from`.
      auto settled = [&](const RunErrors& r, const auto& ref2, int from) {
        const std::size_t w = std::size_t(o.transient_window);
        std::optional<int> at;
        for (std::size_t f = r.idx.size() >= w ? r.idx.size() - w + 1 : 0; f-- > 0;) {
          double we = 0, wr = 0;
          for (std::size_t b = f; b < f + w; ++b) {
            we += r.e2[b];
            wr += ref2(b);
          }
          if (!(std::sqrt(we) <= 1.01 * std::sqrt(wr))) break;
          at = tr_frames[r.idx[f]] - from;
        }
        return at ? nlohmann::json(*at) : nlohmann::json(nullptr);
      };
      // The uninterrupted run: the right model from the telemetry's first frame, lead frames
      // before the other two start; its errors on every evaluated frame.
      const RunErrors uninterrupted = run_transient(g, 0, false, 0, true);
      std::vector<double> ue2(tr_frames.size(), 0.0);
      for (std::size_t b = 0; b < uninterrupted.idx.size(); ++b)
        ue2[uninterrupted.idx[b]] = uninterrupted.e2[b];
      for (int run = 0; run < 2; ++run) {
        const char* label = run == 0 ? "start" : "update";
        const int from = run == 0 ? 0 : n_tr;
        const RunErrors r =
            run_transient(run == 0 ? g : *before_update, lead, run == 1, from, false);
        nlohmann::json rj;
        rj["frames_to_1pct"] = settled(
            r, [&](std::size_t b) { return tr_conv2[r.idx[b]]; }, from);
        rj["frames_to_1pct_uninterrupted"] = settled(
            r, [&](std::size_t b) { return ue2[r.idx[b]]; }, from);
        for (std::size_t b = 0; b < r.idx.size(); ++b) {
          const std::size_t i = r.idx[b];
          rj["frames"].push_back(tr_frames[i] - from);
          rj["error_nm"].push_back(std::sqrt(r.e2[b] / n_sci));
          rj["converged_error_nm"].push_back(std::sqrt(tr_conv2[i] / n_sci));
          rj["uninterrupted_error_nm"].push_back(std::sqrt(ue2[i] / n_sci));
          rj["distance_to_uninterrupted_nm"].push_back(std::sqrt(r.w2[b] / n_sci));
          if (tr_csv)
            std::fprintf(tr_csv, "%s,%d,%s,%d,%.6g,%.6g,%.6g,%.6g,%.6g\n", name.c_str(), iterations,
                         label, tr_frames[i] - from, std::sqrt(r.e2[b] / n_sci),
                         std::sqrt(tr_conv2[i] / n_sci), std::sqrt(r.d2[b] / n_sci),
                         std::sqrt(ue2[i] / n_sci), std::sqrt(r.w2[b] / n_sci));
        }
        tj[label] = rj;
      }
      pj["transient"] = tj;
    }
    j[name] = pj;
  }
  progress.update(cases);  // the warm-start curves stop once flat
  progress.finish();
  if (cold_csv) std::fclose(cold_csv);
  if (warm_csv) std::fclose(warm_csv);
  if (tr_csv) std::fclose(tr_csv);

  if (o.common.json) {
    print_json(j, o.common);
    return 0;
  }
  std::printf("%s: %td unknowns, offsets", g.name().c_str(), g.n_unknowns());
  for (int f : g.offsets_frames()) std::printf(" %d", f);
  std::printf(" frames\nuncorrected %.1f nm, converged error %.1f nm (1%% target %.1f nm; the "
              "cold frames' %.1f nm, target %.1f nm)\n",
              j["uncorrected_nm"].get<double>(), reference.truth(), target, cold_reference.truth(),
              cold_target);
  for (const std::string& name : o.preconditioners) {
    auto show = [&](const char* mode) {
      const auto& v = j[name][mode]["iterations_to_1pct"];
      std::printf("  %-7s %-9s iterations to 1%%: %s\n", name.c_str(), mode,
                  v.is_null() ? "not reached" : std::to_string(v.get<int>()).c_str());
    };
    show("cold");
    show("previous");
    show("advected");
    if (n_tr > 0)
      for (const char* phase : {"start", "update"}) {
        const auto& t = j[name]["transient"];
        auto frames = [](const nlohmann::json& v) {
          return v.is_null() ? std::string("not reached") : std::to_string(v.get<int>());
        };
        std::printf("  %-7s frames to 1%% after the %s (%d per frame): %s of the converged "
                    "error, %s of the run uninterrupted for %d frames\n",
                    name.c_str(), phase, t["iterations_per_frame"].get<int>(),
                    frames(t[phase]["frames_to_1pct"]).c_str(),
                    frames(t[phase]["frames_to_1pct_uninterrupted"]).c_str(),
                    t["lead_frames"].get<int>());
      }
  }
  return 0;
}

void add_converge(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<ConvergeOptions>();
  CLI::App* sub = app.add_subcommand(
      "converge", "convergence of CG, Jacobi-PCG and FDPCG: cold, warm and advected starts");
  o->common.add_to(*sub);
  sub->add_option("--frames", o->frames, "steady-state frames evaluated")
      ->check(count_in(1, 1'000'000));
  sub->add_option("--burn-in", o->burn_in, "frames before the evaluation")
      ->check(count_in(0, 1'000'000));
  sub->add_option("--cold-frames", o->cold_frames, "frames of the cold-start study")
      ->check(count_in(1, 10'000));
  sub->add_option("--cold-iterations", o->cold_iterations, "iterations of the cold-start study")
      ->check(count_in(1, kMaxIterations));
  sub->add_option("--warm-max-fd", o->warm_max_fd, "largest FDPCG count per frame tried")
      ->check(count_in(1, 1000));
  sub->add_option("--warm-max", o->warm_max_other, "largest CG/Jacobi count per frame tried")
      ->check(count_in(1, 1000));
  sub->add_option("--tolerance", o->tolerance, "relative residual of the converged solution")
      ->check(positive_number());
  sub->add_option("--transient-frames", o->transient_frames,
                  "frames of the transient study from a cold start, and again after a wind "
                  "update (0: none)")
      ->check(count_in(0, 100'000));
  sub->add_option("--transient-every", o->transient_every,
                  "evaluate every n-th frame of the transient study")
      ->check(count_in(1, 100'000));
  sub->add_option("--transient-window", o->transient_window,
                  "evaluated frames combined in the transient's 1% test")
      ->check(count_in(1, 1000));
  sub->add_option("--transient-lead", o->transient_lead,
                  "frames the uninterrupted run of the transient study runs before the other "
                  "two start (-1: twice --transient-frames)")
      ->check(count_in(-1, 1'000'000));
  sub->add_option("--transient-iterations", o->transient_iterations,
                  "iterations per frame of the transient study (0: the warm study's count for "
                  "the previous-solution start, or 2 where it found none)")
      ->check(count_in(0, kMaxIterations));
  sub->add_option("--start-iterations", o->start_iterations,
                  "iterations of the transient runs' start frames (the cold one, and the first "
                  "whose history holds every offset; 0: the frames' count)")
      ->check(count_in(0, kMaxIterations));
  sub->add_option("--start-preconditioner", o->start_preconditioner,
                  std::string("the transient runs' start-frame preconditioner (default: the "
                              "run's own): ") +
                      kPreconditionerNames)
      ->check(preconditioner_name());
  sub->add_option("--update-wind-ms", o->update_wind_ms,
                  "the transient's wind update: the model's winds start this much slower along "
                  "each layer's direction and the update sets them right (m/s)")
      ->check(finite_in(-50, 50));
  sub->add_option("--seed", o->seed, "atmosphere and noise seed");
  sub->add_option("--sim-oversampling", o->sim_oversampling,
                  "phase samples per subaperture side in the WFS simulation")
      ->check(count_in(1, sim::kMaxSimOversampling));
  sub->add_option("--threads", o->threads, "OpenMP threads (0: all)")->check(thread_count());
  sub->add_option("--coarse-spacing", o->coarse_spacing,
                  "fd-coarse: fine nodes between the coarse nodes of each layer")
      ->check(count_in(kMinCoarseSpacing, kMaxCoarseSpacing));
  sub->add_option("--coarse-layer-spacings", o->coarse_layer_spacings,
                  "fd-coarse: one coarse spacing per layer, in the configuration's layer order "
                  "(replaces --coarse-spacing)")
      ->delimiter(',')
      ->check(count_in(kMinCoarseSpacing, kMaxCoarseSpacing));
  sub->add_option("--preconditioners", o->preconditioners,
                  std::string("any of ") + kPreconditionerNames)
      ->delimiter(',')
      ->check(preconditioner_name());
  sub->add_option("--out", o->out_dir,
                  "write <name>_cold.csv, <name>_warm.csv (and <name>_transient.csv) here");
  sub->callback([o, &exit_code] { exit_code = run_converge(*o); });
}
const bool registered = register_subcommand(&add_converge);

}  // namespace
}  // namespace tomo::cli
