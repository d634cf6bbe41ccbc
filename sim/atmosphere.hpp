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
#pragma once

#include <cstdint>
#include <vector>

#include "core/config.hpp"
#include "core/geometry.hpp"
#include "sim/phase_screen.hpp"

namespace tomo::sim {

struct ScreenOptions {
  double spacing_m = 0.0;  // 0: automatic (see above)
  // The screens are sized for at least this speed on every layer (a wind that will change,
  // change_wind; 0: the layers' own).
  double min_speed_ms = 0.0;
  int size = 0;             // 0: automatic, per layer; otherwise n for every layer
  double duration_s = 0.0;  // keep footprints off the seam for |t| <= duration_s
  bool subharmonics = true;
  int max_size = 4096;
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

  // OPD (metres) of layer l at layer coordinates (x, y) metres, time t seconds.
  [[nodiscard]] double opd(int l, double x, double y, double t) const {
    const Layer& a = layers_[l];
    const ScreenLayout& s = layouts_[l];
    const Change& c = changes_[l];
    if (!(t > c.t))
      return screens_[l].sample(x - a.wind_x_ms * t + s.origin_x, y - a.wind_y_ms * t + s.origin_y);
    const double dx = a.wind_x_ms * c.t + c.x * (t - c.t);
    const double dy = a.wind_y_ms * c.t + c.y * (t - c.t);
    return screens_[l].sample(x - dx + s.origin_x, y - dy + s.origin_y);
  }
  // OPD seen from aperture point (ax, ay) towards `star` at time t: the sum over the layers.
  [[nodiscard]] double path(const GuideStar& star, double ax, double ay, double t) const;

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
};

}  // namespace tomo::sim
