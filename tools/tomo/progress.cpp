#include "tools/tomo/progress.hpp"

#include <unistd.h>

#include <cstdio>

namespace tomo::cli {

Progress::Progress(std::string what, std::int64_t total, bool quiet, double log_every_s)
    : what_(std::move(what)),
      total_(total),
      quiet_(quiet),
      terminal_(isatty(fileno(stderr)) != 0),
      every_s_(terminal_ ? 0.1 : log_every_s),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() {
  if (terminal_ && printed_ && !finished_) std::fputc('\n', stderr);
}

void Progress::update(std::int64_t done) {
  done_ = done;
  if (quiet_) return;
  const auto now = std::chrono::steady_clock::now();
  // Nothing for work that ends within kQuiet_s; then a line every every_s_.
  if (std::chrono::duration<double>(now - start_).count() < kQuiet_s ||
      std::chrono::duration<double>(now - last_).count() < every_s_)
    return;
  last_ = now;
  printed_ = true;
  print(done, false);
}

void Progress::finish() {
  if (quiet_ || finished_) return;
  finished_ = true;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (printed_ || elapsed >= kQuiet_s) print(done_, true);
}

void Progress::print(std::int64_t done, bool last) {
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? double(done) / elapsed : 0.0;
  char line[256];
  if (last)
    std::snprintf(line, sizeof line, "%s: %lld/%lld done in %.1f s (%.1f/s)", what_.c_str(),
                  static_cast<long long>(done), static_cast<long long>(total_), elapsed, rate);
  else {
    const double left = rate > 0 ? double(total_ - done) / rate : 0.0;
    std::snprintf(line, sizeof line, "%s: %lld/%lld (%.0f%%), %.1f/s, %.0f s left", what_.c_str(),
                  static_cast<long long>(done), static_cast<long long>(total_),
                  total_ > 0 ? 100.0 * double(done) / double(total_) : 100.0, rate, left);
  }
  if (terminal_)
    std::fprintf(stderr, "\r\033[K%s%s", line, last ? "\n" : "");
  else
    std::fprintf(stderr, "%s\n", line);
  std::fflush(stderr);
}

}  // namespace tomo::cli
