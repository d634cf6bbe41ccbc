// Wind estimation from the reconstructed layers (the paper's Section 4): the tomographic
// reconstruction separates the turbulence by altitude, and the temporal correlation of each
// reconstructed layer, seen through an aperture-size window, has one peak that moves with the
// layer's wind.
//
// For each layer: per frame, the gradients of the layer's phase in the window (x and y
// differences of neighbouring nodes, which whiten the phase's steep spectrum and so sharpen
// the peak); for each delay dt, the correlation map
//
//   C_dt(D) = sum_t sum_x g_{t - dt}(x) . g_t(x + D) / (pairs at shift D),
//
// accumulated in the Fourier domain (zero-padded to the FFT-friendly size at or above 2n, so
// without wrap-around); its peak, refined
// to a fraction of a node by a parabola through its neighbours in x and in y, is the
// displacement v dt of the pattern (frozen flow: phi(x + v dt, t + dt) = phi(x, t)). The
// velocity is the least-squares fit D(dt) = v dt over the delays whose peak moved at least
// kMinShiftNodes nodes and stays off the edge of the search region |D| <= n/2 nodes (beyond
// which the true peak may lie). Below kMinShiftNodes the refined peak is biased towards zero
// shift, where patterns fixed to the grid (the reconstruction's own errors) add a peak of
// their own. If no delay qualifies: the longest whose peak is off the edge, else the shortest.
//
// The decay of the peak. Frozen flow moves the pattern unchanged; real turbulence also
// decorrelates ("boils"), and the peak's height falls with the delay (Guesalaga et al. 2014;
// the paper's Eq. 3B-1). The heights p(tau) of the peaks inside the search region are fitted
// by least squares in log p,
//
//   p(tau) = p0 exp(-r tau),
//
// p0 < 1 holding what does not move with the layer (noise, errors fixed to the grid, which
// only add to the zero-delay correlation), r the decay rate (1/s) and exp(-r tau) the decay
// ratio f. On reconstructed layers r includes the decorrelation of the reconstruction's own
// errors as the layer moves across the beams, so it is above zero even for frozen flow.
// choose_time_step turns the rates into the multi time-step reconstructor's dt.
#pragma once

#include <complex>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/geometry.hpp"

namespace tomo::wind {

inline constexpr double kMinShiftNodes = 2.0;

// The velocity of a pattern seen through a fixed n x n window, frame after frame.
class PatternVelocity {
 public:
  // delays_frames: distinct delays >= 1, in frames; dx_m: node spacing in the pattern's plane.
  PatternVelocity(int n, double dx_m, double frame_rate_hz, std::vector<int> delays_frames);
  ~PatternVelocity();
  PatternVelocity(const PatternVelocity&) = delete;
  PatternVelocity& operator=(const PatternVelocity&) = delete;

  // One frame: n x n values, row-major, x fastest.
  void add(const double* window);

  struct Estimate {
    double vx_ms = 0.0, vy_ms = 0.0;  // the least-squares velocity
    // Per delay: the peak's displacement (metres) and its height relative to the zero-delay
    // correlation at zero shift (1: the pattern moved without change).
    std::vector<double> shift_x_m, shift_y_m, peak_correlation;
    std::vector<int> delays_frames;  // the delays with at least one frame pair, ascending
    std::vector<bool> used;          // ... and whether the fit used each
    // False when no delay moved kMinShiftNodes inside the search region (the fit fell back
    // to a single delay: a layer too slow for the longest delay, or too fast for the
    // shortest, and then underestimated).
    bool reliable = false;
    // The decay fit p(tau) = p0 exp(-r tau) over the delays whose peak is inside the search
    // region (decay_fitted: at least two such delays with peaks above zero; otherwise rate 0
    // and intercept the one peak, or 0).
    double decay_rate_per_s = 0.0, decay_intercept = 0.0;
    bool decay_fitted = false;
    // Per delay: the correlation map C(D) / C_0(0) for |Dx|, |Dy| <= n/2 nodes (side
    // 2 (n/2) + 1, row-major, x fastest, zero shift at the centre).
    std::vector<std::vector<double>> maps;
    int map_side = 0;
  };
  // Throws std::logic_error before two frames `delays.front()` apart have been added. Uses
  // the object's FFT buffers: not to be called concurrently on one object.
  [[nodiscard]] Estimate estimate() const;

 private:
  struct Fft;
  int n_, pad_;
  double dx_, rate_;
  std::vector<int> delays_;
  std::unique_ptr<Fft> fft_;
  // Ring of the last max_delay + 1 frames' spectra (x gradients then y gradients; in float,
  // which halves the memory traffic that bounds add()), and per delay (index 0: zero delay)
  // the accumulated cross-spectrum (double) and pair count.
  std::vector<std::vector<std::complex<float>>> ring_;
  std::vector<std::vector<std::complex<double>>> cross_;
  std::vector<long> pairs_;
  long frames_ = 0;
};

// The wind of every reconstruction layer of a geometry, from its reconstructed layers frame
// after frame: one PatternVelocity per layer, through the window of one WFS beam's footprint
// (the narrowest, D (1 - h/H) for LGS at range H) centred on the asterism's centre (the mean
// WFS direction), where the layers are seen by several beams and best separated.
//
// Beside a running reconstructor: give add() the layers of each frame (Reconstructor::layers(),
// or a copy from tomo_rtc_layers on another thread), in frame order, and read estimate() when
// enough frames are in; its winds are what Reconstructor::update_wind takes. add() allocates
// nothing; it costs two real FFTs of about (2n)^2 per layer and one cross-spectrum update per
// delay, bound by the memory traffic of the spectra (timed by bench/wind_bench.cpp; the
// figures per frame on the ELT cases are in bench/RESULTS.md), too much to share the
// real-time thread's frame: it belongs on a core of its own, and may be fed every other frame.
// add() and estimate() share the estimators' FFT buffers: call them from one thread (or
// serialise them).
class LayerWindEstimator {
 public:
  // delays_frames: in frames as fed to add(), which come at feed_rate_hz (0: every frame,
  // g.frame_rate_hz(); feeding every other frame halves the cost). Throws
  // std::invalid_argument, naming the layer, if a window would be under 4 nodes.
  LayerWindEstimator(const SystemGeometry& g, const std::vector<int>& delays_frames,
                     double feed_rate_hz = 0.0);
  // g.n_unknowns() values, as Reconstructor::layers() (std::invalid_argument otherwise).
  template <class T>
  void add(const Vec<T>& layers);
  [[nodiscard]] std::vector<PatternVelocity::Estimate> estimate() const;
  [[nodiscard]] int n_layers() const { return int(windows_.size()); }
  [[nodiscard]] int window_nodes(int l) const { return windows_[std::size_t(l)].n; }
  [[nodiscard]] double dx_m(int l) const { return windows_[std::size_t(l)].dx; }
  // Where layer l's window sits: its first node's coordinates on the layer, metres.
  [[nodiscard]] double window_x0_m(int l) const { return windows_[std::size_t(l)].x0; }
  [[nodiscard]] double window_y0_m(int l) const { return windows_[std::size_t(l)].y0; }

 private:
  struct Window {
    Index first;  // the window's first unknown in the stacked layers
    int nx;       // the layer grid's row length
    int n;        // the window's side, nodes
    double dx;
    double x0, y0;  // its first node on the layer, metres
  };
  Index n_unknowns_ = 0;
  std::vector<Window> windows_;
  std::vector<std::unique_ptr<PatternVelocity>> velocity_;
  std::vector<double> buffer_;
};
// The reconstructor's time step from the layers' decay rates (the paper's rule, its Section 3:
// keep the decay ratio f = exp(-r dt) of the layers that matter at or above `threshold`):
//
//   dt = min over layers with fraction >= min_fraction and r > 0 of ln(1 / threshold) / r,
//
// capped at max_dt_s and rounded down to whole frames (at least one). `limiting_layer` is the
// layer that sets it (-1 when max_dt_s does, as when no layer that matters decays). Throws
// std::invalid_argument, naming the value, on sizes that differ, a threshold outside (0, 1),
// a min_fraction outside [0, 1], a rate or fraction that is negative or not finite, or a
// frame rate or max_dt_s not > 0.
struct TimeStep {
  double dt_s = 0.0;
  int frames = 0;
  int limiting_layer = -1;
};
TimeStep choose_time_step(const std::vector<double>& rates_per_s,
                          const std::vector<double>& fractions, double frame_rate_hz,
                          double threshold = 0.7, double min_fraction = 0.05,
                          double max_dt_s = 0.2);

// The number N of past steps of the multi time-step model, at j dt / N (j = 1 .. N), from the
// layers' winds: a further step is worth its cost (as many beams again per frame) only when a
// layer that matters moves, between consecutive steps, by at least min_shift_nodes of its own
// grid (a smaller shift shows the high layers through nearly the same lines of sight). So
//
//   N = max over layers with fraction >= min_fraction of floor(|v_l| dt / (min_shift_nodes dx_l)),
//
// at least 1, at most max_steps and at most dt's frames (the steps fall on distinct frames).
// A layer whose wind is not known should be given speed 0. `fastest_layer` is the layer that
// sets N (-1 when none moves one step's shift). Throws std::invalid_argument, naming the value,
// on sizes that differ, a speed or fraction that is negative or not finite, a spacing not > 0,
// a max_steps under 1, a min_fraction outside [0, 1], a min_shift_nodes not > 0 or a time step
// without frames.
struct PreviousSteps {
  int steps = 1;
  int fastest_layer = -1;
};
PreviousSteps choose_previous_steps(const std::vector<double>& speeds_ms,
                                    const std::vector<double>& dx_m,
                                    const std::vector<double>& fractions, const TimeStep& dt,
                                    int max_steps, double min_fraction = 0.05,
                                    double min_shift_nodes = 1.0);

// The error of an estimated wind, along and across the true wind (the paper's e_par and
// e_perp; across is 90 deg counter-clockwise; +x when the true wind is zero).
struct WindError {
  double parallel_ms = 0.0, perpendicular_ms = 0.0;
};
WindError wind_error(double est_x, double est_y, double true_x, double true_y);

}  // namespace tomo::wind
