// End-to-end MOAO simulation: the Strehl ratio over the field of a single and of a multi
// time-step reconstructor run side by side on the same frozen-flow telemetry (the paper's
// Section 3), in the open loop of an MOAO system.
//
// Threads: the reconstructors and the evaluation use `threads`; the telemetry simulation uses
// OpenMP's default (OMP_NUM_THREADS, or what the caller set: tomo moao --threads sets it).
// Deterministic for a given seed and thread count.
//
// Per frame k: the SH-WFS slopes of the true atmosphere at t_k (sim/telemetry.hpp, with
// noise) go to both real-time reconstructors (engine/reconstructor.hpp: warm-started FDPCG,
// a fixed iteration count); each science direction's output (the aperture-plane OPD on the
// pupil nodes) is the shape of that direction's DM, applied `lag_frames` frames later
// (the paper's 2-frame loop delay). The residual is evaluated against the true OPD at
// t_{k + lag} on a grid `fine_sampling` times finer than the DM's actuators (the nodes),
// the DM surface between actuators being the bilinear interpolation of the actuator values,
// so that the residual holds the DM's fitting error as well as the tomographic, temporal
// and noise errors.
//
// Strehl ratio: for each frame the exact on-axis intensity of the sampled pupil,
// S_k = |<exp(i 2 pi r / lambda)>|^2 (mean over the pupil points, r the residual OPD), and
// the long-exposure Strehl is the mean of S_k over the evaluated frames (the long-exposure
// PSF's peak, the image centred on the mean tilt of zero). k_SR = S_multi / S_single.
//
// The multi time-step reconstructor's model may be given wrong winds (the same error on all
// layers, along and across each layer's wind), to study the tolerance to wind-estimation
// errors; the truth keeps the configured winds.
//
// With Options::online, a third reconstructor runs beside them on the same slopes: multi
// time-step, with a model that starts with no wind (zero on every layer; its grids are those
// of the configured winds, as an RTC sizes them for the winds it expects) and takes the winds
// that an OnlineEstimator (estimation/online.hpp) finds on its own reconstructed layers,
// window after window, through update_wind at a frame boundary (and, with the estimator's
// `profile`, the SLODAR profile through update_profile). The estimator thread runs as in a
// live loop, but the simulation waits for it: before a push when its ring is full (no frame
// is dropped) and after the last frame of each window until that window's estimate is
// published, so that a wind update always lands on the same frame and the run stays
// deterministic (std::runtime_error if a window fails instead). The profile's updates
// (`profile`) are not waited for: the frame that takes one depends on the thread's timing.
//
// With Options::check(), a second pair (single and multi) runs on the same slopes with another
// burn-in or iteration count and is evaluated on the same frames: a paired test of whether the
// main pair is in its steady state, free of the window-to-window spread of the turbulence.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "core/config.hpp"
#include "core/geometry.hpp"
#include "estimation/online.hpp"
#include "sim/telemetry.hpp"

#include <Eigen/Core>

namespace tomo::moao {

// The pupil on a grid `sampling` times finer than `nodes`, and the bilinear interpolation of
// node values (the DM's actuators) onto it.
class FinePupil {
 public:
  FinePupil(const Telescope& telescope, const Grid& nodes, int sampling);

  [[nodiscard]] const Grid& grid() const { return fine_; }  // the whole fine rectangle
  [[nodiscard]] Index n_points() const { return Index(points_.size()); }  // inside the pupil
  [[nodiscard]] Index point_index(Index p) const { return points_[std::size_t(p)].fine; }
  // The residual OPD (metres) at the pupil points: truth (on grid()) minus the bilinear
  // interpolation of `dm` (on the nodes). residual.size() == n_points().
  template <class V>
  void residual(const Eigen::VectorXd& truth, const V& dm, Eigen::VectorXd& residual) const;

 private:
  struct Point {
    Index fine;     // index in grid()
    Index node;     // lower-left node of its cell
    double wx, wy;  // bilinear weights of the next node in x and in y
  };
  Grid nodes_, fine_;
  std::vector<Point> points_;
};

// |<exp(i 2 pi r / lambda)>|^2 over the entries of r (OPD, metres): the on-axis intensity of a
// uniformly sampled pupil with residual r, relative to a perfect one.
double strehl(const Eigen::VectorXd& residual_m, double wavelength_m);
// Piston-removed rms of r, nm.
double rms_nm(const Eigen::VectorXd& residual_m);

// The bound of Options::fine_sampling (a 60x60 DM sampled 16 times finer has 1M residual points).
inline constexpr int kMaxFineSampling = 16;

struct Options {
  int frames = 400;    // evaluated frames (after the burn-in)
  int burn_in = 400;   // frames reconstructed before the evaluation starts (the
                       // warm-started solver needs a few hundred to reach its steady state)
  int lag_frames = 2;  // the DM shape from frame k meets the turbulence of frame k + lag
  double wavelength_m = 1.65e-6;
  int fine_sampling = 2;  // residual points per actuator pitch, 1 to kMaxFineSampling
  int iterations = 4;     // PCG iterations per frame, both reconstructors
  bool single_precision = true;
  int threads = 0;                           // 0: OpenMP's default
  double wind_error_parallel_ms = 0.0;       // multi model: wind speed error along the wind
  double wind_error_perpendicular_ms = 0.0;  // ... and across it (90 deg counter-clockwise)
  std::uint64_t seed = 1;
  int sim_oversampling = 2;  // WFS phase samples per subaperture side
  bool noise = true;
  sim::NoiseDraw noise_draw = sim::NoiseDraw::kGaussian;  // sim/telemetry.hpp
  sim::Boiling boiling;  // the simulated atmosphere's (sim/atmosphere.hpp; frozen flow by default)
  // The on-line model's reconstructor and its estimator (above); its `apply` is forced on.
  bool online = false;
  OnlineEstimatorOptions online_estimator;
  // Called after each frame with (frames done, frames in all), on the calling thread.
  std::function<void(int done, int total)> progress;
  // Pictures (Result::images): the long-exposure PSF of every direction and the residual OPD
  // of evaluated frame `residual_frame` (0-based after the burn-in; -1: the last).
  bool images = false;
  int residual_frame = -1;
  // > 0: also the Strehl as the paper measures it (DirectionResult::strehl_box_*), in a box
  // of this side (radians; the paper's is 1 arcsec).
  double strehl_box_rad = 0.0;
  // > 0: also the ensquared energy (DirectionResult::ee_*), the share of the long-exposure
  // PSF's light in a box of this side (radians; the paper's on RAVEN: 140 mas).
  double ee_box_rad = 0.0;
  // The paired steady-state check (DirectionResult::strehl_check_*): with check_burn_in >= 0
  // or check_iterations > 0, a second single and multi time-step pair runs on the same slopes
  // and is evaluated on the same frames, started cold check_burn_in frames before the
  // evaluation (-1: with the main pair, burn_in frames before it) at check_iterations per
  // frame (0: `iterations`). The two pairs see the same turbulence and the same noise, so the
  // difference of their k_SR is what the burn-in or the iterations alone make of it, without
  // the spread of another evaluation window.
  int check_burn_in = -1;    // -1 or 0 to burn_in
  int check_iterations = 0;  // 0 or 1 to kMaxIterations
  [[nodiscard]] bool check() const { return check_burn_in >= 0 || check_iterations > 0; }
};

// The pictures of a run with Options::images: per direction, for the single (index 0) and the
// multi (1) time-step reconstructor,
//   psf: the long-exposure PSF at the Strehl wavelength, the mean over the evaluated frames of
//        |FFT(P exp(2 pi i r / lambda))|^2 on the fine pupil zero-padded to twice its side,
//        centred (the zero frequency at pixel side/2), relative to the peak of the perfect
//        PSF: its peak is the long-exposure Strehl ratio; pixels of lambda / (2 side dx_fine);
//   residual: the residual OPD (metres) of one frame on the fine grid, NaN outside the pupil.
struct Images {
  Grid fine;                 // the residual's grid; the PSF is 2 fine.nx x 2 fine.ny
  double psf_pixel_rad = 0;  // the PSF's pixel scale
  int residual_frame = 0;
  std::vector<std::array<Eigen::ArrayXXd, 2>> psf;       // [direction][0 single, 1 multi]
  std::vector<std::array<Eigen::VectorXd, 2>> residual;  // likewise
};

struct DirectionResult {
  Direction direction;
  double strehl_single = 0.0, strehl_multi = 0.0;
  double residual_nm_single = 0.0, residual_nm_multi = 0.0;  // rms over the frames
  // With Options::strehl_box_rad: the long-exposure PSF's peak over its light in the box,
  // against the perfect PSF's peak over its light in the same box (the paper's measure).
  double strehl_box_single = 0.0, strehl_box_multi = 0.0;
  // With Options::ee_box_rad: the share of the PSF's light in that box.
  double ee_single = 0.0, ee_multi = 0.0;
  // With Options::online: the on-line model's reconstructor.
  double strehl_online = 0.0, residual_nm_online = 0.0;
  // With Options::check(): the check pair's.
  double strehl_check_single = 0.0, strehl_check_multi = 0.0;
};

// With Options::online: what the estimator did, and the model's winds at the end.
struct OnlineResult {
  std::uint64_t windows = 0, applied = 0, profiles = 0, dropped = 0;
  std::vector<int> window_end_frames;        // the frame after which each window's update was made
  std::vector<double> wind_x_ms, wind_y_ms;  // the model's winds at the end, per layer
  std::vector<bool> reliable;                // of the last window, per layer
  std::vector<double> cn2_fraction;          // the last profile (empty: none)
  std::string error;                         // the last refusal (empty: none)
  int frames_not_ok = 0;
};

struct Result {
  std::vector<DirectionResult> directions;  // in the order of g.science()
  std::vector<int> multi_offsets_frames;
  int frames_not_ok_single = 0, frames_not_ok_multi = 0;  // FrameStatus not ok() (none expected)
  int frames_not_ok_check = 0;                            // the check pair's, both together
  double seconds = 0.0;
  double strehl_box_rad = 0.0;  // the box used (clipped to the PSF's field), 0 without
  double ee_box_rad = 0.0;      // likewise
  Images images;                // with Options::images
  OnlineResult online;          // with Options::online
};

// Runs the simulation on `g` (completed; its science directions are the evaluated ones and its
// time offsets the multi time-step reconstructor's; the single one uses offset 0 only).
// Throws std::invalid_argument, naming it, when g has no past offset or no science direction,
// or an option is out of range.
Result simulate(const SystemGeometry& g, const AtmosphereConfig& atmosphere,
                const Options& options);

// The model winds of the multi time-step reconstructor: each layer's wind plus `parallel` m/s
// along it and `perpendicular` m/s across it (a layer without wind takes +x as its direction).
std::vector<Layer> wind_with_error(std::vector<Layer> layers, double parallel,
                                   double perpendicular);

}  // namespace tomo::moao
