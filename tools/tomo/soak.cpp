// tomo soak: a long run through the C interface with corrupted input and updates from another
// thread, against a clean run of the same telemetry.
//
// Two reconstructors are created from the same resolved configuration and options, `clean`
// and `dirty`, and fed the same simulated telemetry (the first --telemetry-frames frames of
// the configuration's atmosphere, replayed in a loop). Only `dirty` sees the corruption,
// drawn from a fixed seed, frame by frame:
//   - NaN bursts: 1 to 20 frames with a tenth of the slopes NaN or Inf;
//   - outliers: 1 to 5 slopes of 1 rad, 1e12 rad or 0.01 rad;
//   - garbage bursts: 1 to 20 frames of 0.01 rad everywhere;
//   - flags: a random subaperture, or a whole WFS;
//   - refused calls: a frame of the wrong length, NULL slopes, out-of-range flags, which must
//     return their error code and change nothing.
// A second thread updates both reconstructors with the same random winds, Cn2 fractions and
// noise every --update-every frames (and tries a NaN wind, which both must refuse). The last
// --quiet-tail frames are clean and take no update.
//
// Checked and reported: the allocations of the real-time thread over the loop (0 expected),
// non-finite outputs (none expected), the frames each status counts, and the drift: the
// relative rms difference of the science outputs of dirty and clean, its maximum and its value
// at the end of the quiet tail. The exit status is 1 when an allocation, a non-finite output
// or an unexpected return code was seen, or when the final drift exceeds --max-drift.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "c_api/tomo_c.h"
#include "tools/alloc_counter/alloc_counter.hpp"
#include "tools/tomo/command.hpp"
#include "tools/tomo/progress.hpp"
#include "tools/tomo/study.hpp"

namespace tomo::cli {
namespace {

struct SoakOptions {
  CommonOptions common;
  long long frames = 100000;
  int telemetry_frames = 1000;
  int threads = 2;
  int update_every = 2000;  // frames between two updates of the other thread (0: none)
  int quiet_tail = 3000;    // last frames without corruption or update
  double max_drift = 0.01;
  std::uint64_t seed = 1;
  std::vector<std::string> corrupt;  // the kinds of corruption; empty: all
  [[nodiscard]] bool has(const char* kind) const {
    return corrupt.empty() || std::find(corrupt.begin(), corrupt.end(), kind) != corrupt.end();
  }
};

// A handle that is destroyed with its scope.
struct Rtc {
  tomo_rtc* h = nullptr;
  Rtc(const std::string& yaml, const tomo_rtc_options& o) {
    if (tomo_rtc_create_from_string(yaml.c_str(), nullptr, 0, &o, &h) != TOMO_OK)
      throw std::runtime_error(std::string("tomo soak: ") + tomo_last_create_error());
  }
  ~Rtc() { tomo_rtc_destroy(h); }
  Rtc(const Rtc&) = delete;
  Rtc& operator=(const Rtc&) = delete;
};

// The rms of a - b over the rms of b.
double relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
  double d = 0, r = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    d += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    r += double(b[i]) * b[i];
  }
  return r > 0 ? std::sqrt(d / r) : std::sqrt(d);
}

int run_soak(const SoakOptions& o) {
  const Configuration config = o.common.load_all();
  const SystemGeometry& g = config.geometry;
  const Telemetry tel(config, o.telemetry_frames, o.seed, 2);
  const std::size_t ns = std::size_t(g.n_slopes());
  std::vector<std::vector<float>> frames;
  for (const Eigen::VectorXd& s : tel.slopes) {
    frames.emplace_back(ns);
    for (std::size_t i = 0; i < ns; ++i) frames.back()[i] = float(s[Index(i)]);
  }
  tomo_rtc_options ro;
  tomo_rtc_default_options(&ro);
  ro.threads = o.threads;
  Rtc clean(o.common.resolved, ro), dirty(o.common.resolved, ro);
  const int n_wfs = tomo_rtc_n_wfs(dirty.h), n_layers = tomo_rtc_n_layers(dirty.h);
  std::vector<int> n_valid(static_cast<std::size_t>(n_wfs));
  for (int w = 0; w < n_wfs; ++w) {
    std::size_t first = 0;
    tomo_rtc_wfs_layout(dirty.h, w, &n_valid[std::size_t(w)], &first);
  }
  const std::size_t n_sci = tomo_rtc_science_size(dirty.h);
  std::vector<float> sci_clean(n_sci), sci_dirty(n_sci), in(ns);

  // The other thread: the same updates to both, when the main loop asks for one.
  std::atomic<long long> update_at{-1};  // frame of the requested update, -1: none
  std::atomic<bool> stop{false};
  std::atomic<long long> updates{0}, refused_ok{0}, update_errors{0};
  std::thread updater([&] {
    std::mt19937_64 rng(o.seed * 7919 + 5);
    std::uniform_real_distribution<double> u(0.8, 1.2);
    long long done = -1;
    while (!stop.load()) {
      const long long at = update_at.load();
      if (at == done) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        continue;
      }
      done = at;
      const auto nl = static_cast<std::size_t>(n_layers);
      std::vector<double> wx(nl), wy(nl), f(nl), sigma(static_cast<std::size_t>(n_wfs));
      double sum = 0;
      for (int l = 0; l < n_layers; ++l) {
        wx[std::size_t(l)] = g.layers()[l].wind_x_ms * u(rng);
        wy[std::size_t(l)] = g.layers()[l].wind_y_ms * u(rng);
        f[std::size_t(l)] = g.layers()[l].cn2_fraction * u(rng);
        sum += f[std::size_t(l)];
      }
      for (double& v : f) v /= sum;
      for (int w = 0; w < n_wfs; ++w) sigma[std::size_t(w)] = g.wfs()[w].noise.sigma_rad * u(rng);
      const int kind = int(at / std::max(1, o.update_every)) % 3;
      for (tomo_rtc* h : {clean.h, dirty.h}) {
        int rc = TOMO_OK;
        if (kind == 0) rc = tomo_rtc_update_wind(h, wx.data(), wy.data(), n_layers);
        if (kind == 1) rc = tomo_rtc_update_profile(h, f.data(), n_layers);
        if (kind == 2) rc = tomo_rtc_update_noise(h, sigma.data(), n_wfs);
        // A wind so fast that the footprints leave the grids is refused; anything else
        // is a finding.
        if (rc != TOMO_OK && rc != TOMO_ERR_ARGUMENT) ++update_errors;
        std::vector<double> bad = wx;
        bad[0] = std::nan("");
        if (tomo_rtc_update_wind(h, bad.data(), wy.data(), n_layers) == TOMO_ERR_ARGUMENT)
          ++refused_ok;
        else
          ++update_errors;
      }
      ++updates;
    }
  });

  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::uniform_int_distribution<std::size_t> any_slope(0, ns - 1);
  tomo_frame_status st, cs;
  tomo_frame_status_init(&st);
  tomo_frame_status_init(&cs);
  long long nan_left = 0, garbage_left = 0, flagged = 0, refused = 0, wrong_codes = 0;
  long long nonfinite_outputs = 0, failed = 0, held = 0, outliers = 0, nonfinite = 0;
  long long corrupted_frames = 0;
  double max_drift = 0, final_drift = 0;
  const long long first_counted = 20;  // threads started, caches warm
  std::size_t alloc_before = 0;
  Progress progress("tomo soak: frames", o.frames, o.common.quiet);
  const auto t0 = std::chrono::steady_clock::now();
  for (long long k = 0; k < o.frames; ++k) {
    if (k == first_counted) alloc_before = thread_allocation_count();
    const std::vector<float>& f = frames[std::size_t(k) % frames.size()];
    const bool tail = k >= o.frames - o.quiet_tail;
    if (o.update_every > 0 && !tail && k % o.update_every == o.update_every / 2) update_at.store(k);
    std::copy(f.begin(), f.end(), in.begin());
    if (!tail) {
      const double r = u01(rng);
      if (nan_left == 0 && garbage_left == 0) {
        if (r < 1e-3 && o.has("nan"))
          nan_left = 1 + static_cast<long long>(u01(rng) * 20);
        else if (r >= 1e-3 && r < 1.2e-3 && o.has("garbage"))
          garbage_left = 1 + static_cast<long long>(u01(rng) * 20);
      }
      if (nan_left > 0) {
        --nan_left;
        for (std::size_t i = 0; i < ns; ++i)
          if (u01(rng) < 0.1) in[i] = u01(rng) < 0.5 ? std::nanf("") : INFINITY;
      }
      if (garbage_left > 0) {
        --garbage_left;
        std::fill(in.begin(), in.end(), 0.01f);
      }
      if (u01(rng) < 1e-2 && o.has("outliers")) {
        constexpr float kValues[] = {1.0f, 1e12f, -0.01f};
        const int n = 1 + int(u01(rng) * 5);
        for (int i = 0; i < n; ++i) in[any_slope(rng)] = kValues[std::size_t(u01(rng) * 3) % 3];
      }
      if (u01(rng) < 1e-2 && o.has("flags")) {
        const int w = int(u01(rng) * n_wfs) % n_wfs;
        const int rc = u01(rng) < 0.2
                           ? tomo_rtc_flag_wfs(dirty.h, w)
                           : tomo_rtc_flag_subaperture(dirty.h, w,
                                                       int(u01(rng) * n_valid[std::size_t(w)]) %
                                                           n_valid[std::size_t(w)]);
        wrong_codes += rc != TOMO_OK;
        ++flagged;
      }
      if (u01(rng) < 1e-3 && o.has("refused")) {  // refused calls: each must change nothing
        wrong_codes += tomo_rtc_reconstruct(dirty.h, in.data(), ns - 1, &st) != TOMO_ERR_SIZE;
        wrong_codes += tomo_rtc_reconstruct(dirty.h, nullptr, ns, &st) != TOMO_ERR_ARGUMENT;
        wrong_codes += tomo_rtc_flag_wfs(dirty.h, n_wfs) != TOMO_ERR_ARGUMENT;
        wrong_codes += tomo_rtc_flag_subaperture(dirty.h, 0, 1 << 30) != TOMO_ERR_ARGUMENT;
        refused += 4;
      }
      corrupted_frames += std::equal(in.begin(), in.end(), f.begin()) ? 0 : 1;
    }
    const int rc_clean = tomo_rtc_reconstruct(clean.h, f.data(), ns, &cs);
    const int rc = tomo_rtc_reconstruct(dirty.h, in.data(), ns, &st);
    wrong_codes += rc_clean != TOMO_OK;
    wrong_codes += rc != TOMO_OK && rc != TOMO_ERR_SOLVER;
    failed += rc == TOMO_ERR_SOLVER;
    held += st.held;
    outliers += st.outlier_subapertures;
    nonfinite += st.nonfinite_subapertures;
    tomo_rtc_science(clean.h, 0, sci_clean.data(), n_sci);
    tomo_rtc_science(dirty.h, 0, sci_dirty.data(), n_sci);
    for (float v : sci_dirty) nonfinite_outputs += std::isfinite(v) ? 0 : 1;
    final_drift = relative_difference(sci_dirty, sci_clean);
    if (k >= first_counted) max_drift = std::max(max_drift, final_drift);
    progress.update(k + 1);
  }
  const std::size_t allocations = thread_allocation_count() - alloc_before;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  stop.store(true);
  updater.join();
  progress.finish();

  nlohmann::json j;
  j["config"] = g.name();
  j["frames"] = o.frames;
  j["telemetry_frames"] = o.telemetry_frames;
  j["threads"] = o.threads;
  j["seconds"] = seconds;
  j["allocations_realtime_thread"] = allocations;
  j["nonfinite_outputs"] = nonfinite_outputs;
  j["unexpected_return_codes"] = wrong_codes + update_errors.load();
  j["corrupted_frames"] = corrupted_frames;
  j["flag_calls"] = flagged;
  j["refused_calls"] = refused + refused_ok.load();
  j["updates"] = updates.load();
  j["frames_failed"] = failed;
  j["frames_held"] = held;
  j["outlier_subapertures"] = outliers;
  j["nonfinite_subapertures"] = nonfinite;
  j["drift"] = {{"max", max_drift}, {"final", final_drift}, {"quiet_tail_frames", o.quiet_tail}};
  const bool ok = allocations == 0 && nonfinite_outputs == 0 && j["unexpected_return_codes"] == 0 &&
                  final_drift <= o.max_drift;
  j["ok"] = ok;
  if (o.common.json) {
    print_json(j, o.common);
  } else {
    std::printf("%s: %lld frames in %.0f s, %lld corrupted, %lld updates\n", g.name().c_str(),
                o.frames, seconds, corrupted_frames, updates.load());
    std::printf("allocations on the real-time thread %zu, non-finite outputs %lld, unexpected "
                "return codes %lld\n",
                allocations, nonfinite_outputs, j["unexpected_return_codes"].get<long long>());
    std::printf("frames failed %lld, held %lld; outliers %lld, non-finite subapertures %lld\n",
                failed, held, outliers, nonfinite);
    std::printf("drift (science rms difference / clean): max %.3g, after the %d quiet frames "
                "%.3g (limit %.3g)\n",
                max_drift, o.quiet_tail, final_drift, o.max_drift);
  }
  return ok ? 0 : 1;
}

void add_soak(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<SoakOptions>();
  o->common.config = "small";
  CLI::App* sub = app.add_subcommand(
      "soak", "long run through the C interface with corrupted input and updates from another "
              "thread, against a clean run");
  o->common.add_to(*sub);
  sub->add_option("--frames", o->frames, "frames")->check(count_in(1, kMaxFrames));
  sub->add_option("--telemetry-frames", o->telemetry_frames, "simulated frames, replayed in a loop")
      ->check(count_in(10, 100000));
  sub->add_option("--threads", o->threads, "OpenMP threads of each reconstructor")
      ->check(thread_count());
  sub->add_option("--update-every", o->update_every,
                  "frames between two updates from the other thread (0: none)")
      ->check(count_in(0, kMaxFrames));
  sub->add_option("--quiet-tail", o->quiet_tail, "last frames without corruption or update")
      ->check(count_in(0, kMaxFrames));
  sub->add_option("--max-drift", o->max_drift,
                  "largest relative science difference allowed at the end")
      ->check(finite_in(0, 1e6));
  sub->add_option("--seed", o->seed, "seed of the telemetry and the corruption");
  sub->add_option("--corrupt", o->corrupt, "the kinds of corruption (default: all)")
      ->check(CLI::IsMember({"nan", "outliers", "garbage", "flags", "refused"}))
      ->delimiter(',');
  sub->callback([o, &exit_code] {
    if (o->quiet_tail >= o->frames)
      throw ConfigError("--quiet-tail", std::to_string(o->quiet_tail),
                        "fewer than --frames (" + std::to_string(o->frames) + ")");
    exit_code = run_soak(*o);
  });
}

const bool registered = register_subcommand(&add_soak);

}  // namespace
}  // namespace tomo::cli
