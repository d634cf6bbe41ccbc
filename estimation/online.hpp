// Estimation beside the live loop: a thread of its own that takes each frame's reconstructed
// layers (and slopes) from the real-time thread, estimates the winds and the profile, and
// hands them to the reconstructor through its update path.
//
//   real-time thread                         estimator thread
//   rec.reconstruct(slopes)
//   est.push(slopes)  --- ring of frames -->  LayerWindEstimator::add(layers)   (estimation/wind)
//     copies into a preallocated slot;        Slodar::add(slopes)               (estimation/slodar)
//     never allocates, locks or waits;        every window: the winds (reliable layers only;
//     when the ring is full the frame is        the others keep the model's) -> update_wind;
//     dropped and counted                       every profile window: the profile fitted at
//                                               the layers -> update_profile
//                                             the rebuild runs here; the reconstructor takes the
//                                             new model at its next frame boundary
//
// The ring is single-producer single-consumer: a slot is written by push() and published by a
// release store of the head; the estimator reads it after an acquire load and frees it with a
// release store of the tail. Frames enter one in `feed_every` (the estimator's cost per frame,
// the layer correlation's FFTs, is larger than a fast frame's budget; bench/RESULTS.md).
//
// Windows: the wind estimate uses the fed frames of one window (window_s of frames), then
// starts again from none, so that it follows a wind that changes; the profile uses
// profile_window_s (SLODAR's covariances converge slowly: docs/wind.md). The first delay of
// the layer correlation must be at least one fed frame.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "engine/reconstructor.hpp"
#include "estimation/slodar.hpp"
#include "estimation/wind.hpp"

namespace tomo {

struct OnlineEstimatorOptions {
  double window_s = 1.0;  // the winds: one estimate per window of frames
  std::vector<double> delays_s = {0.025, 0.05, 0.1, 0.2};  // the layer correlation's delays
  int feed_every = 1;                                      // one frame in this many enters the ring
  int ring_frames = 64;                                    // the ring's capacity, frames
  bool profile = false;                                    // also the SLODAR profile of the slopes
  double profile_window_s = 20.0;
  bool apply = true;  // hand the estimates to the reconstructor (update_wind, update_profile)
};

// What the estimator published last.
struct OnlineEstimate {
  std::uint64_t windows = 0;     // wind estimates made (0: none yet)
  std::uint64_t last_frame = 0;  // the frame number (FrameStatus::frame) of the last frame used
  std::vector<double> wind_x_ms, wind_y_ms;  // per reconstruction layer
  std::vector<bool> reliable;                // per layer (PatternVelocity::Estimate::reliable)
  std::uint64_t profiles = 0;                // profile estimates made
  std::vector<double> cn2_fraction;          // per layer, the last profile (empty: none yet)
  double r0_m = 0.0;
  std::uint64_t applied = 0;  // updates the reconstructor accepted
  std::string error;          // why the last refused update was refused (empty: none)
};

template <class T>
class OnlineEstimator {
 public:
  // Between frames, on the thread that owns `rec` (reads its geometry); starts the estimator
  // thread. `rec` must outlive this object. Throws std::invalid_argument, naming the option,
  // on options out of range (a delay under one fed frame, two delays of one fed frame, a window
  // shorter than the longest delay plus one frame, a ring of fewer than 2 frames) or when
  // `profile` is asked of a geometry with no pair of WFS for SLODAR.
  OnlineEstimator(Reconstructor<T>& rec, const OnlineEstimatorOptions& options = {});
  // Stops the thread (it finishes the frame it has) and joins it.
  ~OnlineEstimator();
  OnlineEstimator(const OnlineEstimator&) = delete;
  OnlineEstimator& operator=(const OnlineEstimator&) = delete;

  // Real-time thread, after each reconstruct(): this frame's layers (rec.layers()) and
  // `slopes` (the frame's, geometry().n_slopes() values; read only with `profile`) into the
  // ring, for one frame in feed_every. False when the frame was not taken: not its turn,
  // or the ring full (then counted in dropped()), or slopes of another length. No allocation,
  // lock or wait.
  bool push(ConstVecView<T> slopes, std::uint64_t frame) noexcept;
  [[nodiscard]] std::uint64_t dropped() const noexcept {
    return dropped_.load(std::memory_order_relaxed);
  }
  // Frames the estimator thread has taken from the ring.
  [[nodiscard]] std::uint64_t consumed() const noexcept {
    return tail_.load(std::memory_order_acquire);
  }
  // Any thread: a copy of what was published last.
  [[nodiscard]] OnlineEstimate latest() const;
  [[nodiscard]] const OnlineEstimatorOptions& options() const { return o_; }
  [[nodiscard]] int window_frames() const { return window_frames_; }  // fed frames per window
  [[nodiscard]] const std::vector<int>& delays_frames() const { return delays_frames_; }

 private:
  void run();
  void estimate_winds(std::uint64_t frame);
  void estimate_profile(std::uint64_t frame);
  Reconstructor<T>& rec_;
  OnlineEstimatorOptions o_;
  SystemGeometry g_;  // the geometry at construction (its grids and layers)
  std::vector<double> altitudes_;
  std::vector<int> delays_frames_;
  int window_frames_ = 0, profile_frames_ = 0;
  double feed_rate_hz_ = 0.0;
  // The ring: per slot the layers and the slopes (double, as Slodar takes them) and the
  // frame number.
  struct Slot {
    Vec<T> layers;
    Eigen::VectorXd slopes;
    std::uint64_t frame = 0;
  };
  std::vector<Slot> ring_;
  std::atomic<std::uint64_t> head_{0}, tail_{0}, dropped_{0};
  std::uint64_t pushed_turn_ = 0;  // real-time thread only: frames offered
  // Estimator thread only.
  std::unique_ptr<wind::LayerWindEstimator> wind_;
  std::unique_ptr<slodar::Slodar> slodar_;
  int in_window_ = 0, in_profile_ = 0;
  std::vector<double> model_x_, model_y_;  // the winds the model has now
  // Published.
  mutable std::mutex published_mutex_;
  OnlineEstimate published_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace tomo
