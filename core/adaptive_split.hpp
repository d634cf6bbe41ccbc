// A contiguous split of n fixed work items over a team of threads that follows the threads'
// speeds. The cores of a shared machine run at different speeds, and which one is slower
// changes within the hour (bench/RESULTS.md, "The frame budget: where two threads lose"): an
// even split then waits for the slower one at every barrier. After each use every thread
// records the seconds its part took, and update() moves the shares a quarter of the way toward
// those that would have balanced them, each kept between a quarter of and twice an even share.
// The items are the same whatever the split, so a result that does not depend on which thread
// runs an item does not depend on the split either. Allocates only at construction; one team
// uses it at a time.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/types.hpp"

namespace tomo {

class AdaptiveSplit {
 public:
  explicit AdaptiveSplit(int threads)
      : share_(std::size_t(std::max(1, threads)), 1.0 / std::max(1, threads)),
        seconds_(share_.size(), 0.0) {}

  [[nodiscard]] int threads() const { return int(share_.size()); }
  [[nodiscard]] const std::vector<double>& shares() const { return share_; }

  // Thread t's items are [begin(t, n), begin(t + 1, n)); begin(0, n) = 0, begin(threads(), n) = n.
  [[nodiscard]] Index begin(int t, Index n) const noexcept {
    if (t >= threads()) return n;
    double cumulative = 0.0;
    for (int u = 0; u < t; ++u) cumulative += share_[std::size_t(u)];
    return std::clamp(Index(std::llround(cumulative * double(n))), Index(0), n);
  }

  // Thread t's part of the last use took `seconds`.
  void record(int t, double seconds) noexcept { seconds_[std::size_t(t)] = seconds; }

  // After a use of n items (every thread recorded): the shares move toward the measured rates.
  void update(Index n) noexcept {
    const int team = threads();
    for (int t = 0; t < team; ++t)
      if (begin(t + 1, n) - begin(t, n) <= 0 || !(seconds_[std::size_t(t)] > 0.0))
        return;  // nothing to learn from
    // Each thread's rate (items per second) in place of its time, before a share changes.
    double total = 0.0;
    for (int t = 0; t < team; ++t) {
      double& rate = seconds_[std::size_t(t)];
      rate = double(begin(t + 1, n) - begin(t, n)) / rate;
      total += rate;
    }
    double sum = 0.0;
    for (int t = 0; t < team; ++t) {
      double& s = share_[std::size_t(t)];
      s = std::clamp(0.75 * s + 0.25 * seconds_[std::size_t(t)] / total, 0.25 / team, 2.0 / team);
      sum += s;
    }
    for (double& s : share_) s /= sum;
    std::fill(seconds_.begin(), seconds_.end(), 0.0);  // each use records afresh
  }

  // Sets the shares (normalised to sum to 1; each must be positive): for a caller that knows
  // its threads' speeds, and for tests. Returns false, changing nothing, when one is not.
  bool set_shares(const std::vector<double>& shares) noexcept {
    if (shares.size() != share_.size()) return false;
    double sum = 0.0;
    for (const double s : shares) {
      if (!(s > 0.0) || !std::isfinite(s)) return false;
      sum += s;
    }
    for (std::size_t t = 0; t < share_.size(); ++t) share_[t] = shares[t] / sum;
    return true;
  }

 private:
  std::vector<double> share_, seconds_;
};

}  // namespace tomo
