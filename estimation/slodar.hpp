// SLODAR: the turbulence profile from the spatial cross-covariances of the slopes of pairs of
// Shack-Hartmann WFS (Wilson 2002; Butterley, Wilson & Sarazin 2006, MNRAS 369, 835).
//
// Two WFS looking in directions theta_A and theta_B see a thin layer at altitude h through
// footprints shifted by h (theta_B - theta_A). Their slope maps are then correlated at the
// subaperture offset delta (B's subaperture minus A's, aperture plane) where the footprints
// coincide, c delta d = -h (theta_B - theta_A), c = 1 - h/H the cone factor (1 for an NGS):
// the cross-covariance as a function of delta is a sum of one "impulse response" per altitude,
// weighted by that altitude's Cn2 dh. Measured (averaged over frames and over the subaperture
// pairs at each offset) and fitted with the theoretical impulse responses, non-negatively,
// it gives the profile.
//
// Measurement. Per frame, per WFS and axis, the slope map (n x n, zero outside the valid
// subapertures) is Fourier transformed (zero-padded to P >= 2n - 1, so without wrap-around);
// per pair of WFS and axis the cross-spectra conj(F_A) F_B are summed over frames. At
// estimate(), their inverse transform is the summed cross-correlation X(delta); the
// covariance at delta is
//
//   C(delta) = [X(delta) / T - sum_p m_A(p) m_B(p + delta)] / N(delta),
//
// T the frames, m the time-mean slope maps (remove_mean; else m = 0), N(delta)
// the number of subaperture pairs at that offset. x slopes with x slopes, y with y.
//
// Theory. Slope s_x of a subaperture of side d is (1/d) sum_k t_k [phi(E+_k) - phi(E-_k)]
// over points of its two x edges (trapezoidal weights t, q intervals: the simulation's edge
// rule, sim/telemetry.hpp), the points mapped onto the layer (a -> c a + h theta). With the
// von Karman covariance B(r) of the layer's OPD (core/turbulence.hpp), the covariance
// of two slopes whose subaperture centres lie R apart on the layer is
//
//   (1/d^2) sum_k sum_m t_k t_m [B(R + u+_m - u+_k) - B(R + u-_m - u+_k)
//                                - B(R + u+_m - u-_k) + B(R + u-_m - u-_k)],   u = c e,
//
// e the edge points' offsets from the centre, R = c delta d + h (theta_B - theta_A). It is
// linear in Cn2 dh (B scales as r0^(-5/3)): the impulse response R_h is computed at
// r0 = 1 m, so that the fit's coefficient of altitude h is r0_h^(-5/3), the part of
// r0^(-5/3) = sum_h r0_h^(-5/3) that lies at h. The model's outer scale is the geometry's.
//
// The fit. Pairs of WFS of one range (both NGS, or LGS at one range: then the footprints'
// scale is the same and R depends on delta alone), in different directions and with the same
// subaperture grid; per pair and axis, the offsets within `band_subapertures` of the line
// through delta = 0 along -(theta_B - theta_A) (where the layers' peaks lie) with at least
// `min_pairs` subaperture pairs. With `auto_covariances`, each WFS with itself too, at the
// offsets |dx|, |dy| <= 2 except 0 (whose noise variance would bias it): they see every
// altitude and so fix the total, above the highest altitude the cross pairs resolve as well.
// Each value is weighted by sqrt(N(delta)); the non-negative least-squares solution
// (Lawson & Hanson) gives r0_h^(-5/3) per altitude. Then
//
//   r0 = (sum_h r0_h^(-5/3))^(-3/5),   fraction_h = r0_h^(-5/3) / sum,
//   Cn2 dh_h = r0_h^(-5/3) / (0.423 k^2),   k = 2 pi / 500 nm.
//
// Altitudes: `altitudes_m`, or the grid from 0 in steps of the finest resolution of the
// pairs (d / |theta_B - theta_A| for the widest baseline) up to the highest altitude any pair
// resolves (its offset n - 1, with the cone: h = k d / (|dtheta| + k d / H)), at most
// `max_altitude_m`.
//
// Left out: tip-tilt removal (an LGS WFS cannot measure its tilt; our simulation's LGS slopes
// keep it, and the theory does too); pairs of different ranges (an NGS with an LGS), which are
// listed as not used.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace tomo::slodar {

inline constexpr double kDefaultMaxAltitudeM = 20e3;
// The most altitudes a fit takes (its normal matrix is dense).
inline constexpr int kMaxAltitudes = 400;

struct Options {
  std::vector<double> altitudes_m;  // the fit's altitudes, >= 0, ascending; empty: automatic
  double max_altitude_m = kDefaultMaxAltitudeM;  // the automatic grid's top
  bool auto_covariances = true;
  double band_subapertures = 1.0;  // offsets this close to the baseline's line enter the fit
  int min_pairs = 0;               // offsets with fewer subaperture pairs are left out (0: n)
  int edge_points = 4;             // intervals q of the edge rule of the theory
  // Covariances about each subaperture's time-mean slope (what a real WFS needs: its static
  // aberrations and reference offsets) rather than about 0. With frozen flow the mean over T
  // seconds also takes out the turbulence that varies only across the wind on scales the
  // aperture does not sweep, and biases the slopes across it low: off for simulated
  // telemetry, whose slopes have no static part (docs/wind.md, "The mean", gives the sizes).
  bool remove_mean = true;
  // Delays (frames as fed to add(), ascending, distinct, >= 1) of temporal cross-covariances
  // <s_A(t) s_B(t + tau)> kept beside the spatial ones, for the wind estimate of Guesalaga
  // et al. (cross_correlation_winds). Memory: the spectra of the last max delay + 1 frames.
  std::vector<int> delays_frames;
};

// One pair of WFS (a == b: a WFS with itself, the auto-covariance).
struct Pair {
  int a = 0, b = 0;
  bool used = false;
  std::string why_not;          // when not used
  double baseline_rad = 0.0;    // |theta_B - theta_A|
  double resolution_m = 0.0;    // the altitude of offset 1: d / |dtheta| (0 for a == b)
  double max_altitude_m = 0.0;  // the altitude of offset n - 1
  int offsets = 0;              // per axis, the offsets in the fit
};

struct Profile {
  std::vector<double> altitude_m;  // the fit's altitudes
  std::vector<double> fraction;    // per altitude, of the total (sums to 1)
  std::vector<double> cn2_dh_m13;  // per altitude, Cn2 dh in m^(1/3)
  double r0_m = 0.0;               // at 500 nm, the whole atmosphere
  long frames = 0;
  std::vector<Pair> pairs;
  // The fit's weighted residual over the weighted data, rms: how well the impulse responses
  // explain the measured covariances.
  double relative_residual = 0.0;
};

class Slodar {
 public:
  // Throws std::invalid_argument, naming the option or the geometry's fault, when no pair of
  // WFS can be used or the options are out of range.
  explicit Slodar(const SystemGeometry& g, Options options = {});
  ~Slodar();
  Slodar(const Slodar&) = delete;
  Slodar& operator=(const Slodar&) = delete;

  // One frame's slopes, g.n_slopes() values in the engine's layout (std::invalid_argument
  // otherwise; a frame with a value that is not finite is refused the same way and not
  // counted). Allocates nothing.
  void add(const Eigen::Ref<const Eigen::VectorXd>& slopes);
  [[nodiscard]] long frames() const { return frames_; }
  // The frames that follow form a new sequence: no delayed pair reaches back before it (the
  // next realisation of a simulation, a gap in the telemetry). Allocates nothing.
  void restart() { sequence_start_ = frames_; }
  [[nodiscard]] const std::vector<Pair>& pairs() const { return pairs_; }
  [[nodiscard]] const std::vector<double>& altitudes_m() const { return altitudes_; }
  // The fit at altitudes_m(); std::logic_error before 2 frames, std::domain_error when it
  // finds no turbulence.
  [[nodiscard]] Profile estimate() const;
  // The same covariances fitted at other altitudes (a reconstructor's layers: the profile
  // that update_profile takes, better than moving a finer profile's fractions onto them,
  // which spreads a layer between two bins over three layers): 1 to kMaxAltitudes altitudes
  // from 0 to the larger of max_altitude_m and the fit's highest altitude, in any order.
  [[nodiscard]] Profile estimate(const std::vector<double>& altitudes_m) const;

  // The measured covariance of pair p on axis (0: x, 1: y) at offset (dx, dy) subapertures,
  // |dx|, |dy| <= n - 1, and its theoretical impulse response for one altitude (r0 = 1 m), and
  // the count N(delta). For tests and pictures.
  // lag: 0 for the spatial covariance, k >= 1 for the delay delays_frames[k - 1].
  [[nodiscard]] double measured(int p, int axis, int dx, int dy, int lag = 0) const;
  [[nodiscard]] double response(int p, int axis, int dx, int dy, double altitude_m) const;
  // ... at a continuous offset.
  [[nodiscard]] double response(int p, int axis, double dx, double dy, double altitude_m) const;
  [[nodiscard]] long count(int p, int dx, int dy) const;
  [[nodiscard]] int n_subapertures() const { return n_; }
  [[nodiscard]] double pitch_m() const { return pitch_; }
  [[nodiscard]] const std::vector<int>& delays_frames() const { return o_.delays_frames; }
  // The subaperture offset (B's minus A's, continuous) where pair p sees altitude h at zero
  // delay: -h (theta_B - theta_A) / (c d).
  [[nodiscard]] std::pair<double, double> offset_of(int p, double altitude_m) const;
  [[nodiscard]] double cone(int p, double altitude_m) const;

 private:
  struct Fft;
  struct Theory;
  int n_ = 0, pad_ = 0;
  double pitch_ = 0.0;
  double table_top_m_ = 0.0;  // the theory's table covers altitudes up to this
  Options o_;
  std::vector<Pair> pairs_;
  std::vector<double> altitudes_;
  Index n_slopes_ = 0;
  std::vector<Direction> directions_;  // per WFS
  std::vector<double> ranges_;         // per WFS (infinity: NGS)
  std::vector<int> wfs_of_;            // the WFS that enter a used pair
  std::vector<Index> offset_;          // per WFS: its first slope
  std::vector<std::vector<int>> valid_;
  std::unique_ptr<Fft> fft_;
  std::unique_ptr<Theory> theory_;
  // Per frame of the ring (the last max delay + 1), WFS and axis: the spectrum, at
  // (slot * n_wfs + w) * 2 + axis; per WFS and axis: the summed slope maps.
  std::vector<std::vector<std::complex<double>>> spectrum_;
  std::vector<std::vector<double>> sum_;
  int slots_ = 1, n_wfs_ = 0;
  // Per used pair, lag and axis (at (u * lags + lag) * 2 + axis): the summed cross-spectra;
  // per lag the frame pairs in them; per used pair: N(delta), P x P.
  std::vector<std::vector<std::complex<double>>> cross_;
  std::vector<long> lag_pairs_;
  std::vector<std::vector<double>> counts_;
  long frames_ = 0, sequence_start_ = 0;
  // The covariance maps, P x P per used pair and axis, from the last estimate() (filled on
  // demand by measured()).
  mutable std::vector<std::vector<double>> covariance_;
  mutable long covariance_frames_ = -1;
  void compute_covariances() const;
  [[nodiscard]] Eigen::MatrixXd design(const std::vector<double>& altitudes) const;
  [[nodiscard]] Profile fit(const std::vector<double>& altitudes, const Eigen::MatrixXd& a,
                            const Eigen::MatrixXd& normal) const;
  [[nodiscard]] int used_index(int p) const;
};

// The wind of a layer from the temporal cross-covariances of the slopes (Guesalaga et al.
// 2014, MNRAS 440, 1925: the peaks of the spatio-temporal cross-correlations move with the
// layers' winds). Per altitude h and delay tau, the maps of every used pair (both axes) are
// shifted so that h's zero-delay peak is at the origin (offset_of) and summed: h's peak adds
// up there and moves with its wind, the other layers' peaks sit at other places in each pair
// and spread. The peak is tracked over the delays, ascending: at the first, the sum's maximum
// within the displacement of a wind of max_speed_ms; at each next, within 1 + |s'| / 4
// subapertures of s' = the last displacement scaled to this delay. Refined by a parabola on
// each axis, it is the displacement c d s (s in subapertures) of the layer; the wind is the
// least-squares fit of
// displacement = v tau over the delays whose peak moved at least kMinShiftSubapertures and
// stays inside |s| < n / 2. Unreliable (the fit fell back to the longest delay inside) when
// none did. The other layers' peaks are modelled and taken out first: their impulse
// responses, with the strengths of the profile fitted at `altitudes_m`, displaced by their
// current wind estimates (three rounds over the layers, strongest first; the first round
// starts with them where they are at zero delay). The cost grows as the layers squared times
// the pairs times the map's (2n - 1)^2 offsets.
inline constexpr double kMinShiftSubapertures = 1.0;
struct CrossCorrelationWind {
  double altitude_m = 0.0;
  double vx_ms = 0.0, vy_ms = 0.0;
  bool reliable = false;
  std::vector<double> shift_x_m, shift_y_m;  // per delay, on the layer
  std::vector<bool> used;
};
// feed_rate_hz: the rate of the frames given to add(). std::logic_error without delays or
// before the longest delay has a frame pair.
inline constexpr double kDefaultMaxSpeedMs = 50.0;
std::vector<CrossCorrelationWind> cross_correlation_winds(const Slodar& s,
                                                          const std::vector<double>& altitudes_m,
                                                          double feed_rate_hz,
                                                          double max_speed_ms = kDefaultMaxSpeedMs);

// The first of `altitudes_m` that is not finite, >= 0 and above the one before (-1: none), as
// Options::altitudes_m must be.
int first_bad_altitude(const std::vector<double>& altitudes_m);

// The fractions of a profile moved onto other altitudes (a reconstructor's layers): each
// altitude's share goes to the two layers around it, linearly in altitude (all of it to the
// lowest or highest layer below or above them). Sums to 1.
std::vector<double> map_to_layers(const std::vector<double>& altitudes_m,
                                  const std::vector<double>& fractions,
                                  const std::vector<double>& layer_altitudes_m);

// Non-negative least squares min |A x - y| subject to x >= 0, from the normal equations
// (M = A^T A, v = A^T y; Lawson & Hanson's active set). M symmetric positive semi-definite.
Eigen::VectorXd nnls(const Eigen::MatrixXd& m, const Eigen::VectorXd& v);

}  // namespace tomo::slodar
