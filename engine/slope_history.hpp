// The slope history of the real-time reconstructor: the last `depth` frames of all WFS
// (depth = the largest time offset + 1), each stored sanitised with the flags of the
// subapertures it keeps.
//
// push() stores one frame: a valid subaperture with a NaN or Inf slope, flagged by the caller
// for this frame (flag_subaperture, flag_wfs; the flags hold for one frame only), or with an
// x or y slope beyond its WFS's limit (an outlier: the reconstructor's limits are a number of
// expected rms, and the WFS's range) is not kept: its slopes are stored as zeros and its keep flag is 0, so the noise weights of
// every beam that later sees this frame drop it (FrameWeights::assign_masked). The frames are
// a ring indexed by the frame counter; nothing allocates after construction.
#pragma once

#include <cstdint>
#include <vector>

#include "core/geometry.hpp"

namespace tomo {

template <class T>
class SlopeHistory {
 public:
  explicit SlopeHistory(const SystemGeometry& g);

  [[nodiscard]] int depth() const { return depth_; }
  [[nodiscard]] Index frame_slopes() const { return frame_slopes_; }
  // Valid subapertures of all WFS, and where WFS w's begin among them and among the slopes.
  [[nodiscard]] Index n_valid() const { return wfs_valid_offset_.back(); }
  [[nodiscard]] Index wfs_valid_offset(int w) const { return wfs_valid_offset_[w]; }
  [[nodiscard]] Index wfs_slope_offset(int w) const { return wfs_slope_offset_[w]; }

  // Flags for the next pushed frame only. s: index among the valid subapertures of WFS `wfs`.
  // False, and nothing flagged, when an index is out of range.
  [[nodiscard]] bool flag_subaperture(int wfs, int s) noexcept;
  [[nodiscard]] bool flag_wfs(int wfs) noexcept;

  struct Counts {
    int nonfinite_subapertures = 0;  // not kept for a NaN or Inf slope
    int flagged_subapertures = 0;    // not kept for a flag (including whole WFS)
    int flagged_wfs = 0;             // WFS all of whose subapertures were flagged
    int outlier_subapertures = 0;    // not kept for a slope beyond its WFS's limit
    Index kept = 0;                  // subapertures kept
  };
  // Stores `slopes` (frame_slopes() values) as the newest frame and clears the flags.
  // `limits`: per WFS, the largest |slope| kept (infinity: no limit); nullptr: none.
  // `threads`: OpenMP threads over the WFS (the result does not depend on it).
  Counts push(const T* slopes, const T* limits = nullptr, int threads = 1) noexcept;
  // Marks the newest frame as holding nothing (every keep flag 0, its slopes zero): a frame
  // whose solve failed is not replayed by the later frames' time offsets.
  void drop_newest() noexcept;

  // Whether the frame `back` frames before the newest was pushed since construction or the
  // last reset (back = 0: the newest, once one was pushed).
  [[nodiscard]] bool has(int back) const noexcept {
    return pushed_ > start_ && pushed_ - 1 - start_ >= std::uint64_t(back);
  }
  // That frame's slopes (frame_slopes() values) and keep flags (n_valid() values); back < depth.
  [[nodiscard]] const T* frame(int back) const noexcept {
    return slopes_.data() + std::size_t(slot(back)) * frame_slopes_;
  }
  [[nodiscard]] const unsigned char* keep(int back) const noexcept {
    return keep_.data() + std::size_t(slot(back)) * n_valid();
  }
  // Whether that frame kept every valid subaperture of WFS w (all of its keep flags are 1).
  [[nodiscard]] bool all_kept(int back, int w) const noexcept {
    return all_kept_[std::size_t(slot(back)) * n_valid_wfs_.size() + std::size_t(w)] != 0;
  }
  // Forgets every frame (not the flags for the next one): the next push starts a new history.
  void reset() noexcept;

 private:
  [[nodiscard]] int slot(int back) const noexcept {
    const std::uint64_t d = std::uint64_t(depth_);
    return int((pushed_ - 1 + d - std::uint64_t(back) % d) % d);
  }
  int depth_ = 1;
  Index frame_slopes_ = 0;
  std::vector<Index> wfs_slope_offset_, wfs_valid_offset_;
  std::vector<int> n_valid_wfs_;
  std::vector<T> slopes_;                 // frame_slopes x depth
  std::vector<unsigned char> keep_;       // n_valid x depth
  std::vector<unsigned char> all_kept_;   // n_wfs x depth
  std::vector<unsigned char> flag_next_;  // n_valid
  std::vector<Counts> wfs_counts_;        // push's, per WFS
  std::uint64_t pushed_ = 0;              // frames pushed since construction
  std::uint64_t start_ = 0;               // pushed_ at the last reset
};

}  // namespace tomo
