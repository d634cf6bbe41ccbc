// tomo jitter: the latency tail of the machine itself, to read a reconstructor's beside.
//
// Each "frame" is a number of OpenMP parallel regions (a frame of the reconstructor opens a
// few dozen) of fixed arithmetic on registers: no memory traffic, no allocation, nothing that
// depends on data. The work is calibrated on the fastest of a few trial frames to take
// --work-ms (so the median comes out a little above it). Whatever
// spread the frames then show is what the operating system, the other tenants of the machine
// and the thread wake-ups add to a constant amount of work; a reconstructor's p99.9 / median
// on the same threads cannot be expected to be lower.
//
// With --memory-mib M the regions stream through a buffer of M MiB instead (each thread its
// own part, a fixed number of values per region, carrying on where the last region stopped):
// the same fixed work, but bound by memory, as a reconstructor's passes over its vectors and
// spectra are. Above the caches it also sees what other tenants' memory traffic adds.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <vector>

#include "tools/tomo/command.hpp"

namespace tomo::cli {
namespace {

struct JitterOptions {
  int threads = 2;
  int frames = 10000;
  int regions = 20;
  double work_ms = 2.0;
  double memory_mib = 0.0;  // > 0: stream through a buffer of this size instead of registers
  bool json = false;
};

// The buffer of --memory-mib, split into one part per thread, and each part's next value.
struct Stream {
  std::vector<double> values;
  std::vector<std::size_t> next;
  std::size_t part = 0;
};

// `n` steps of 8 independent multiply-add chains on every thread of one parallel region.
double region(long n, int threads) {
  double total = 0;
#pragma omp parallel num_threads(threads) reduction(+ : total)
  {
    double x[8];
    for (int c = 0; c < 8; ++c) x[c] = 1.0 + 1e-3 * (c + omp_get_thread_num());
    for (long i = 0; i < n; ++i)
      for (double& v : x) v = v * 0.999999 + 1e-6;
    for (double v : x) total += v;
  }
  return total;
}

// `n` values of every thread's part of the buffer updated in place (v = 0.999999 v + 1e-6,
// which stays near 1), wrapping around the part.
double region(long n, int threads, Stream& s) {
  double total = 0;
#pragma omp parallel num_threads(threads) reduction(+ : total)
  {
    const int t = omp_get_thread_num();
    double* v = s.values.data() + std::size_t(t) * s.part;
    std::size_t at = s.next[std::size_t(t)];
    for (std::size_t left = std::size_t(n); left > 0;) {
      const std::size_t m = std::min(left, s.part - at);
      for (std::size_t i = at; i < at + m; ++i) v[i] = v[i] * 0.999999 + 1e-6;
      at = at + m == s.part ? 0 : at + m;
      left -= m;
    }
    s.next[std::size_t(t)] = at;
    total += v[at];
  }
  return total;
}

using Clock = std::chrono::steady_clock;

double frame_ms(long n, const JitterOptions& o, Stream& s, double& sink) {
  const auto t0 = Clock::now();
  for (int r = 0; r < o.regions; ++r)
    sink += s.values.empty() ? region(n, o.threads) : region(n, o.threads, s);
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

int run_jitter(const JitterOptions& o) {
  double sink = 0;
  Stream stream;
  if (o.memory_mib > 0) {
    // At least a cache line per thread, so that no two threads write the same line.
    stream.part = std::max<std::size_t>(
        8, std::size_t(o.memory_mib * 1024 * 1024 / sizeof(double)) / std::size_t(o.threads));
    stream.values.assign(stream.part * std::size_t(o.threads), 1.0);
    stream.next.assign(std::size_t(o.threads), 0);
  }
  // Calibrate: steps per region for a frame of work_ms, from the fastest of a few trial frames.
  long n = 10000;
  for (int round = 0; round < 3; ++round) {
    double best = 1e300;
    for (int k = 0; k < 5; ++k) best = std::min(best, frame_ms(n, o, stream, sink));
    n = std::max(1L, long(double(n) * o.work_ms / best));
  }
  for (int k = 0; k < 100; ++k) frame_ms(n, o, stream, sink);  // warm-up
  std::vector<double> latency;
  latency.reserve(std::size_t(o.frames));
  for (int k = 0; k < o.frames; ++k) latency.push_back(frame_ms(n, o, stream, sink));

  nlohmann::json j;
  j["threads"] = o.threads;
  j["frames"] = o.frames;
  j["regions_per_frame"] = o.regions;
  j["work_ms"] = o.work_ms;
  j["memory_mib"] = o.memory_mib;
  j["latency_ms"] = latency_summary(latency);
  const double median = j["latency_ms"]["median"].get<double>();
  j["p99_over_median"] = j["latency_ms"]["p99"].get<double>() / median;
  j["p999_over_median"] = j["latency_ms"]["p999"].get<double>() / median;
  j["checksum"] = sink;  // keeps the work from being optimised away
  if (o.json) {
    print_json(j);
    return 0;
  }
  const auto& l = j["latency_ms"];
  std::printf("fixed work of %.3f ms in %d parallel regions per frame, %d thread(s), %d frames",
              o.work_ms, o.regions, o.threads, o.frames);
  if (o.memory_mib > 0) std::printf(", streaming through %.1f MiB", o.memory_mib);
  std::printf("\n");
  std::printf("latency [ms]: median %.3f  p99 %.3f  p99.9 %.3f  max %.3f;  p99.9 / median %.2f\n",
              median, l["p99"].get<double>(), l["p999"].get<double>(), l["max"].get<double>(),
              j["p999_over_median"].get<double>());
  return 0;
}

void add_jitter(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<JitterOptions>();
  CLI::App* sub = app.add_subcommand(
      "jitter", "latency spread of fixed work on this machine (the floor under tomo run's tail)");
  sub->add_option("--threads", o->threads, "OpenMP threads")->check(count_in(1, max_threads()));
  sub->add_option("--frames", o->frames, "frames timed")->check(count_in(1, kMaxFrames));
  sub->add_option("--regions", o->regions, "OpenMP parallel regions per frame")
      ->check(count_in(1, 10'000));
  sub->add_option("--work-ms", o->work_ms, "median duration of a frame's work, ms")
      ->check(positive_number());
  sub->add_option("--memory-mib", o->memory_mib,
                  "stream through a buffer of this many MiB instead of working on registers "
                  "(0: registers)")
      ->check(CLI::Range(0.0, 65536.0));
  sub->add_flag("--json", o->json, "print a machine-readable summary on standard output");
  sub->callback([o, &exit_code] { exit_code = run_jitter(*o); });
}
const bool registered = register_subcommand(&add_jitter);

}  // namespace
}  // namespace tomo::cli
