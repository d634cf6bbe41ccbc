// Frozen-flow atmosphere: one von Karman screen per true turbulence layer (AtmosphereConfig),
// translated by the wind (simulation truth; the reconstructor sees only slopes).
//
//   opd_l(x, y, t) = screen_l(x - v_l t + o_l)                          (metres of OPD)
//   path(star, a, t) = sum_l opd_l(a (1 - h_l/H) + h_l theta, t)        (cone for an LGS)
//
// so that phi(x, t - tau) = phi(x + v tau, t) (docs/physics.md). The constant o_l (the
// screen origin) puts the centre of layer l's footprint box at the centre of its screen, as
// far as possible from the subharmonic seam (phase_screen.hpp), which lies at distance L/2
// from that centre.
//
// Screen layout (one spacing for all layers, one size per layer), unless ScreenOptions fix it:
//   - footprint box of layer l: every WFS beam (half-width D_w/2 (1 - h/H), centre h theta)
//     and every science beam (half-width D/2, centre h theta) at t = 0; extent E_l is its
//     larger side;
//   - required side L_l = max(2 E_l, E_l + 2 |v_l| T) with T = ScreenOptions::duration_s, so
//     that no footprint reaches the seam for |t| <= T (and at least twice the footprint, so
//     the FFT part's periodicity does not correlate opposite footprint edges);
//   - spacing = smallest subaperture pitch / 4; if a screen would then exceed 2048 x 2048
//     nodes, spacing = pitch / 2 for all layers;
//   - n_l = the smallest even 7-smooth integer (2^a 3^b 5^c 7^d, FFT friendly; at least 8)
//     >= L_l / spacing, capped at ScreenOptions::max_size (4096: 128 MiB per layer) as long
//     as the footprint still fits; std::invalid_argument when it does not.
// For elt_8lgs_wide (30 m, 0.5 m pitch, 7 layers up to 16 km, LGS up to 300") this gives
// spacing 0.125 m and screens from 480^2 to 1152^2 nodes, 28 MB in all.
//
// Boiling (ScreenOptions::boiling; frozen flow is the default). Each layer's pattern, in the
// frame that moves with its wind, is an AR(1) sequence of screens at keyframes t_k = k dt_b
// (dt_b = Boiling::step_s):
//
//   S_0 = the frozen screen,   S_{k+1} = a S_k + sqrt(1 - a^2) N_{k+1},   a = exp(-r dt_b),
//
// N_k fresh screens of the same statistics (seed mix_seed(mix_seed(seed, l), k)), so every
// S_k is a von Karman screen and E[S_k S_{k+m}] = a^m E[S_k^2]. To keep the cost of a
// keyframe down, N_k's FFT part is drawn on a tile of side P and repeated over the screen,
// with the subharmonics of the tile's missing cell over the whole screen
// (make_von_karman_screen's period): P = twice the footprint box, and at least the box plus
// the distance the layer travels in 3 / r, so a repeat comes into view decorrelated by
// exp(-3) or more; at most the screen. Between keyframes,
//
//   S(t) = ((1 - w) S_k + w S_{k+1}) / sqrt((1 - w)^2 + w^2 + 2 w (1 - w) a),  w = t/dt_b - k,
//
// which keeps the variance exact and the correlation at lag tau close to exp(-r tau) (exact
// at multiples of dt_b). The opd is S(t) sampled where frozen flow samples the screen:
// opd_l(x, y, t) = S_l(t)(x - v_l t + o_l), so the pattern moves with the wind and decorrelates
// at the rate r (per second) as it goes. The rate follows the paper's decay ratio of the
// correlation peak (Eq. 3B-1, after Guesalaga et al. 2014), f(tau, v) = 1 - (0.157 v + 0.365)
// tau (v in m/s, tau in s): r = scale (0.157 |v| + 0.365), the exponential with f's slope at
// tau = 0 (where f = 0.7, at tau = 0.3 / r, the exponential gives 0.74); or r = 1 / time_s for
// every layer. The speed is the layer's wind at t = 0 (change_wind leaves the rate alone).
// Keyframes are made by advance(t_from, t_to), which the caller runs before sampling times in
// [t_from, t_to] (t_from never decreasing); each keyframe costs per layer one P x P draw and
// transform, the subharmonics and the mix over the n x n screen (the layers in parallel), and
// the memory of one screen. A refused or failed advance() changes nothing.
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/geometry.hpp"
#include "sim/phase_screen.hpp"

namespace tomo::sim {

struct Boiling {
  enum class Model { kFrozen, kPaper, kTime };
  Model model = Model::kFrozen;
  double scale = 1.0;    // kPaper: a factor on the paper's rate
  double time_s = 0.0;   // kTime: the e-folding time of every layer, seconds
  double step_s = 0.01;  // dt_b, the keyframe spacing, seconds
  // The decorrelation rate r (1/s) of a layer moving at speed_ms (0 for frozen flow).
  [[nodiscard]] double rate_per_s(double speed_ms) const;
};
// "frozen", "paper" or an e-folding time in seconds (> 0), as the command line takes it;
// std::invalid_argument naming the value otherwise. Checks scale and step_s too.
Boiling parse_boiling(const std::string& model, double scale = 1.0, double step_s = 0.01);
const char* to_string(Boiling::Model m);

struct ScreenOptions {
  double spacing_m = 0.0;  // 0: automatic (see above)
  // The screens are sized for at least this speed on every layer (a wind that will change,
  // change_wind; 0: the layers' own).
  double min_speed_ms = 0.0;
  int size = 0;             // 0: automatic, per layer; otherwise n for every layer
  double duration_s = 0.0;  // keep footprints off the seam for |t| <= duration_s
  bool subharmonics = true;
  int max_size = 4096;
  Boiling boiling;
};

// Where a layer's screen sits: n x n nodes spaced dx; screen coordinate = x - v t + origin.
struct ScreenLayout {
  int n = 0;
  double dx = 0.0;
  double origin_x = 0.0;
  double origin_y = 0.0;
  double extent_x = 0.0;  // footprint box at t = 0, metres
  double extent_y = 0.0;
};

// The layouts the constructor uses (cheap: no screen is generated): the layers of `atm`
// under the beams of `g` (its WFS and science directions).
std::vector<ScreenLayout> plan_screens(const AtmosphereConfig& atm, const SystemGeometry& g,
                                       const ScreenOptions& options = {});

class FrozenFlowAtmosphere {
 public:
  // Screens for the layers of `atm`, with its r0 and outer scale, large enough for the beams
  // of `g`; layer l's screen from the seed mix_seed(seed, l).
  FrozenFlowAtmosphere(const AtmosphereConfig& atm, const SystemGeometry& g, std::uint64_t seed,
                       const ScreenOptions& options = {});
  // The atmosphere and geometry of one configuration.
  FrozenFlowAtmosphere(const Configuration& c, std::uint64_t seed,
                       const ScreenOptions& options = {})
      : FrozenFlowAtmosphere(c.atmosphere, c.geometry, seed, options) {}

  [[nodiscard]] int n_layers() const { return static_cast<int>(layers_.size()); }
  [[nodiscard]] const Layer& layer(int l) const { return layers_[l]; }
  [[nodiscard]] const ScreenLayout& layout(int l) const { return layouts_[l]; }
  // The screens themselves; writable so that tests can install known phases.
  [[nodiscard]] PhaseScreen& screen(int l) { return screens_[l]; }
  [[nodiscard]] const PhaseScreen& screen(int l) const { return screens_[l]; }

  // From time t_s on, layer l moves with the wind (wind_x_ms, wind_y_ms): its screen's
  // displacement is v t up to t_s and v t_s + v' (t - t_s) after (the pattern is continuous
  // in time). Size the screens for the faster wind (ScreenOptions::min_speed_ms).
  void change_wind(int l, double t_s, double wind_x_ms, double wind_y_ms);
  // The wind of layer l at time t (m/s).
  [[nodiscard]] double wind_x_ms(int l, double t) const {
    return t > changes_[l].t ? changes_[l].x : layers_[l].wind_x_ms;
  }
  [[nodiscard]] double wind_y_ms(int l, double t) const {
    return t > changes_[l].t ? changes_[l].y : layers_[l].wind_y_ms;
  }

  // OPD (metres) of layer l at layer coordinates (x, y) metres, time t seconds. A boiling
  // atmosphere needs t within the last advance() (covers(t)).
  [[nodiscard]] double opd(int l, double x, double y, double t) const {
    const Layer& a = layers_[l];
    const ScreenLayout& s = layouts_[l];
    const Change& c = changes_[l];
    double sx = 0, sy = 0;
    if (!(t > c.t)) {
      sx = x - a.wind_x_ms * t + s.origin_x;
      sy = y - a.wind_y_ms * t + s.origin_y;
    } else {
      sx = x - (a.wind_x_ms * c.t + c.x * (t - c.t)) + s.origin_x;
      sy = y - (a.wind_y_ms * c.t + c.y * (t - c.t)) + s.origin_y;
    }
    if (boil_.empty()) return screens_[l].sample(sx, sy);
    return boiling_sample(l, sx, sy, t);
  }
  // OPD seen from aperture point (ax, ay) towards `star` at time t: the sum over the layers.
  [[nodiscard]] double path(const GuideStar& star, double ax, double ay, double t) const;

  // Boiling: makes the keyframes that cover [t_from, t_to] and drops those before t_from.
  // t_from may not decrease from one call to the next (std::logic_error), nor be negative
  // (std::invalid_argument). Does nothing for frozen flow.
  void advance(double t_from, double t_to);
  [[nodiscard]] bool boiling() const { return !boil_.empty(); }
  // Whether opd() may be sampled at time t (always, for frozen flow).
  [[nodiscard]] bool covers(double t) const;
  // Layer l's decorrelation rate r, 1/s (0 for frozen flow).
  [[nodiscard]] double decorrelation_rate_per_s(int l) const {
    return boil_.empty() ? 0.0 : boil_[std::size_t(l)].rate;
  }
  [[nodiscard]] const Boiling& boiling_options() const { return boiling_; }

  // The largest |t| for which no t = 0 footprint has reached a seam (infinity without wind).
  [[nodiscard]] double seam_free_time_s() const;
  [[nodiscard]] std::size_t memory_bytes() const;

 private:
  std::vector<Layer> layers_;
  std::vector<ScreenLayout> layouts_;
  std::vector<PhaseScreen> screens_;
  struct Change {
    double t = kInfinity, x = 0.0, y = 0.0;
  };
  std::vector<Change> changes_;  // per layer (t infinite: none)

  // Boiling: per layer, its rate, the AR(1) factor a, and the keyframes first .. first +
  // size - 1 (empty: frozen flow).
  struct Keyframes {
    double rate = 0.0, a = 1.0;
    int period = 0;  // the innovations' tile, nodes
    std::uint64_t seed = 0;
    long first = 0;
    std::deque<PhaseScreen> screens;
  };
  Boiling boiling_;
  double r0_m_ = 0.0, outer_scale_m_ = 0.0;
  bool subharmonics_ = true;
  std::vector<Keyframes> boil_;
  double advanced_from_ = 0.0;
  [[nodiscard]] double boiling_sample(int l, double sx, double sy, double t) const;
};

}  // namespace tomo::sim
