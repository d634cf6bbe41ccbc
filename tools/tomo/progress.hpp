// Progress of long work on standard error: what is being done, done/total, the rate and the
// time left. Nothing for work done within two seconds; after that, on a terminal one line rewritten in place (at most ten times a second); otherwise
// (a log, a pipe) a line at most every `log_every_s` seconds, so that logs stay readable. The
// JSON on standard output is not touched. Silent when quiet.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace tomo::cli {

class Progress {
 public:
  Progress(std::string what, std::int64_t total, bool quiet, double log_every_s = 5.0);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // `done` of the total are done (cheap when nothing is printed: one clock read); the second
  // form also sets the total (work whose size its callee knows).
  void update(std::int64_t done);
  void update(std::int64_t done, std::int64_t total) {
    total_ = total;
    update(done);
  }
  // The last line (the total and the time taken), once.
  void finish();

 private:
  void print(std::int64_t done, bool last);
  std::string what_;
  std::int64_t total_ = 0, done_ = 0;
  static constexpr double kQuiet_s = 2.0;
  bool quiet_ = false, terminal_ = false, finished_ = false, printed_ = false;
  double every_s_ = 5.0;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace tomo::cli
