// The real-time reconstructor: everything allocated at construction, a fixed number of
// warm-started PCG iterations per frame, no allocation per frame.
//
// Per frame, reconstruct(slopes_now):
//  1. pushes the frame into the slope history (SlopeHistory: a ring as deep as the largest
//     offset), which drops every subaperture with a NaN/Inf slope, flagged by the caller
//     for this frame (flag_subaperture / flag_wfs), or an outlier (an x or y slope beyond
//     outlier_sigma times its WFS's expected rms, or beyond max_slope_rad), counted in the
//     status;
//  2. sets this frame's weights (FrameWeights: each beam's C^-1 with the subapertures its
//     frame dropped zeroed; a past frame not yet in the history, the first frames after start,
//     leaves its beams out of A and b, so the first frames use the offsets they have), which
//     the normal operator reads, and builds b from the current and the past frames;
//  3. runs `iterations` PCG iterations from the warm start (WarmStarter: the previous
//     solution, advected by the wind, or zero). With the previous solution as the start and
//     A as it was (no weight changed, no update, no reset), the first residual is carried:
//     b - A x = b - (A x)_previous, where (A x)_previous = b_previous - r_previous is what the
//     last frame's iterations left, so a frame costs one application of A fewer; the true
//     residual is recomputed every residual_period frames, which bounds the rounding drift
//     of the recurrence (held frames do not count);
//  4. keeps the new solution only if the solver ended without breakdown, with finite values
//     and a plausible rms (at most kPlausibleFactor times the model turbulence's OPD rms);
//     otherwise the previous one stays, the status says why, and the frame leaves the
//     history (later frames do not replay it); then ray-traces it to each science direction
//     (the MOAO outputs: aperture-plane OPD on the pupil nodes, NGS geometry).
// A frame of which no subaperture is kept (all of it rejected or flagged) is not solved: the
// previous solution is held (status.held; the past frames it would add were in it already),
// so a burst of garbage leaves the warm start where the last good frame put it.
//
// Updates (new winds, Cn2 fractions or noise, as an estimator supplies) are built by
// update_*() on the caller's thread, off the real-time path, and take effect at the start of
// the next frame (a pointer swap; the replaced model is freed by the next update or the
// destructor, never on the real-time path). The grids stay those of construction: an update
// whose footprints leave them is refused with an exception and changes nothing.
//
// Threads: a fixed OpenMP thread count, static schedules and fixed-order reductions, so the
// same inputs and thread count give bit-identical outputs.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "core/config.hpp"
#include "engine/pcg_solver.hpp"
#include "engine/slope_history.hpp"
#include "engine/warm_start.hpp"
#include "preconditioners/preconditioner.hpp"

namespace tomo {

struct ReconstructorOptions {
  int iterations = 2;                           // PCG iterations per frame (fixed count)
  WarmStart warm_start = WarmStart::kPrevious;  // the advected start gains little over it for
                                                // one more A per frame (docs/solver.md)
  PreconditionerKind preconditioner = PreconditionerKind::kFourier;
  int threads = 0;  // 0: OpenMP's default
  FourierOptions fourier;
  // Reconstructor<double> with the Fourier preconditioner only: run it in float
  // (FourierPreconditionerInFloat; the right-hand side, A and the iterations stay double).
  // Float reconstructors always do, so there it changes nothing.
  bool fourier_in_float = false;
  // The fd-coarse preconditioner's coarse spacing, fine nodes (kMinCoarseSpacing to
  // kMaxCoarseSpacing); the other kinds ignore it.
  int coarse_spacing = 4;
  // Or one spacing per layer, in the geometry's layer order (empty: coarse_spacing on every
  // layer): a finer coarse grid on the high layers, where few beams see a node, costs less
  // than a finer one everywhere (docs/solver.md).
  std::vector<int> coarse_layer_spacings;

  // Outlier rejection (step 1 above): the number of expected rms (expected_slope_rms in
  // core/geometry.hpp: noise and turbulence) beyond which a slope is an outlier, 0: no such
  // test; and the WFS's range, radians, 0: none.
  double outlier_sigma = 8.0;
  double max_slope_rad = 0.0;

  // Step 3: the frames between recomputations of the first residual b - A x0 with the
  // previous solution as the start (1 to kMaxResidualPeriod; 1: every frame, as before the
  // carried residual). Other warm starts always recompute it.
  int residual_period = 64;

  // Start frames: the frame that starts cold (the first, and the first after reset()) and the
  // first frame after it whose history holds every time offset (the past beams join: A
  // changes most). They run `start_iterations` iterations (0: `iterations`), preconditioned
  // by `start_preconditioner` where one is set (a second preconditioner in the model, built
  // with it); every other frame is as above. A start frame costs that many iterations: the
  // loop is not yet closed on it (docs/solver.md, "Starting the real-time reconstructor").
  int start_iterations = 0;
  std::optional<PreconditionerKind> start_preconditioner;

  // The preconditioner factory's options (preconditioner.hpp) these make.
  [[nodiscard]] PreconditionerOptions preconditioner_options() const {
    return {.kind = preconditioner,
            .fourier = fourier,
            .fourier_in_float = fourier_in_float,
            .coarse_spacing = coarse_spacing,
            .coarse_layer_spacings = coarse_layer_spacings,
            .threads = threads};
  }
  [[nodiscard]] PreconditionerOptions start_preconditioner_options() const {
    PreconditionerOptions o = preconditioner_options();
    o.kind = start_preconditioner.value_or(preconditioner);
    return o;
  }
};

struct FrameStatus {
  std::uint64_t frame = 0;  // index of the frame since construction
  PcgStatus solver = PcgStatus::kIterationLimit;
  int iterations = 0;
  int offsets_used = 0;            // time offsets whose frame was in the history
  int nonfinite_subapertures = 0;  // rejected for a NaN or Inf slope
  int flagged_subapertures = 0;    // flagged by the caller (including whole WFS)
  int flagged_wfs = 0;
  int outlier_subapertures = 0;  // rejected as outliers (ReconstructorOptions::outlier_sigma)
  bool held = false;  // no subaperture of this frame kept: not solved, the previous solution held
  bool model_updated = false;  // a pending update took effect at this frame
  bool start_frame = false;    // a start frame (ReconstructorOptions::start_iterations)
  bool wrong_size = false;     // the slope vector had the wrong length: frame refused
  [[nodiscard]] bool ok() const {
    return !wrong_size && (solver == PcgStatus::kConverged || solver == PcgStatus::kIterationLimit);
  }
};

// A solution whose rms exceeds this many times the model turbulence's OPD rms
// (von_karman_opd_variance) is refused (PcgStatus::kImplausible).
inline constexpr double kPlausibleFactor = 100.0;
// The smallest slope noise a float reconstructor takes: below it the weights exceed what the
// float normal equations resolve (a silent loss of accuracy); double takes any.
inline constexpr double kMinFloatSigmaRad = kMinSigmaRad;
// The bound of ReconstructorOptions::residual_period.
inline constexpr int kMaxResidualPeriod = 1'000'000;

template <class T>
class Reconstructor {
 public:
  Reconstructor(const SystemGeometry& g, ReconstructorOptions options = {});
  ~Reconstructor();
  Reconstructor(const Reconstructor&) = delete;
  Reconstructor& operator=(const Reconstructor&) = delete;

  // Real-time path. `slopes` holds one frame, all WFS (geometry().n_slopes() values); a
  // vector of another length is refused (status.wrong_size) and changes nothing.
  FrameStatus reconstruct(ConstVecView<T> slopes) noexcept;
  // Flags for the next frame only (cleared by reconstruct). s: index among the valid
  // subapertures of WFS `wfs`. False, and nothing flagged, when an index is out of range.
  [[nodiscard]] bool flag_subaperture(int wfs, int s) noexcept;
  [[nodiscard]] bool flag_wfs(int wfs) noexcept;

  [[nodiscard]] const Vec<T>& layers() const { return x_; }
  [[nodiscard]] int n_science() const { return static_cast<int>(science_.size()); }
  [[nodiscard]] const Vec<T>& science(int k) const { return science_[k]; }
  [[nodiscard]] const Grid& science_nodes() const { return science_nodes_; }
  // The geometry of the model in use (read it between frames, on the real-time thread).
  [[nodiscard]] const SystemGeometry& geometry() const;
  [[nodiscard]] const ReconstructorOptions& options() const { return options_; }
  [[nodiscard]] std::uint64_t frames() const { return frames_; }
  // Clears the history and the solution (the next frame starts cold; frame numbers go on).
  void reset() noexcept;

  // Between frames, any thread; allocates. Each takes effect at the next frame boundary.
  void update_wind(const std::vector<double>& wind_x_ms, const std::vector<double>& wind_y_ms);
  void update_profile(const std::vector<double>& cn2_fractions);
  void update_noise(const std::vector<double>& sigma_rad);
  // Same grids: the layers' winds and fractions and the noise may change (SystemGeometry's
  // constructor on the grids of the current one says what else must stay).
  void update(const SystemGeometry& g);

  struct Model;  // weights, operators, preconditioner, warm start and science ray tracing
                 // for one geometry

 private:
  bool swap_in_pending() noexcept;
  // Builds a model from latest_ changed by `edit`, and publishes it (serialised updaters).
  template <class Edit>
  void update_with(Edit&& edit);

  ReconstructorOptions options_;
  std::unique_ptr<Model> model_;
  std::mutex update_mutex_;         // serialises updaters (held while a model is built)
  std::mutex pending_mutex_;        // guards pending_/retired_/latest_ (held briefly)
  std::unique_ptr<Model> pending_;  // built by update(), swapped in at a frame boundary
  std::unique_ptr<Model> retired_;  // the replaced model, freed off the real-time path
  SystemGeometry latest_;           // the geometry of the newest model, pending or current
  std::atomic<bool> has_pending_{false};

  Index frame_slopes_ = 0;
  SlopeHistory<T> history_;
  std::vector<const T*> beam_slopes_;  // per beam, its slopes in the history (step 2)
  Vec<T> b_, x_, x_start_;
  PcgWorkspace<T> ws_;
  // A x_ under this frame's weights, as the last solve's recurrence left it (step 3), valid
  // while the weights and the model stay; and the frames it has been carried.
  Vec<T> ax_;
  bool ax_valid_ = false;
  int frames_carried_ = 0;
  // Start frames (ReconstructorOptions::start_iterations): the next sound solve starts cold;
  // the history has not yet held every offset since.
  bool cold_ = true;
  bool filling_ = true;
  Grid science_nodes_;
  std::vector<Vec<T>> science_;
  std::uint64_t frames_ = 0;
};

}  // namespace tomo
