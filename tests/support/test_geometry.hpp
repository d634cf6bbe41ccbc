// Small geometries for the tests, built through the configuration parser.
#pragma once

#include <sstream>
#include <string>
#include <vector>

#include "core/config.hpp"

namespace tomo::test {

// 4 m telescope, 4x4 SH, two NGS and one LGS at 20 km in directions that put the footprints
// at non-integer grid positions, two layers with wind, one previous step of 3 frames.
inline const char* kSmallYaml = R"(
name: test_small
telescope: {diameter_m: 4.0, central_obstruction_m: 0.6}
frame_rate_hz: 100
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0,    cn2_fraction: 0.6, wind_speed_ms: 5.3,  wind_direction_deg: 30}
    - {altitude_m: 4100, cn2_fraction: 0.4, wind_speed_ms: 12.7, wind_direction_deg: 200}
wfs_defaults:
  subapertures: 4
  noise: {sigma_rad: 1.0e-7}
wfs:
  - {radius_arcsec: 21.3, angle_deg: 10}
  - {radius_arcsec: 17.9, angle_deg: 190}
  - {x_arcsec: 3.3, y_arcsec: -7.1, range_m: 20000}
time_offsets: {dt_s: [0.03]}
)";

// The same with every WFS an LGS at 20 km and cone-coordinate grids.
inline const std::vector<std::string> kConeCoordinates = {
    "wfs.0.range_m=20000", "wfs.1.range_m=20000", "reconstruction.cone_coordinates=true"};

// 8 m, 16 x 16 SH, 4 NGS on a 30 arcsec ring, two layers with wind, 400 Hz, single time step
// (the wind estimators' case: layer windows of 17 nodes).
inline const char* kTwoLayers = R"(
name: two_layers
telescope: {diameter_m: 8.0, central_obstruction_m: 0.0}
frame_rate_hz: 400
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0,    cn2_fraction: 0.6, wind_speed_ms: 6.0,  wind_direction_deg: 30}
    - {altitude_m: 6000, cn2_fraction: 0.4, wind_speed_ms: 15.0, wind_direction_deg: 200}
wfs_defaults:
  subapertures: 16
  noise: {sigma_rad: 1.0e-7}
wfs:
  - ring: {count: 4, radius_arcsec: 30, angle0_deg: 0}
)";

// A pupil amplitude map for a WFS of `n` subapertures, m pixels per subaperture side, as an
// override (rows of numbers, row 0 at the lowest y): a non-uniform
// illumination with the lower-left quarter of the first subaperture dark; `key` is the
// override's key ("wfs.0.pupil_amplitude").
inline std::string amplitude_override(const std::string& key, int n, int m) {
  std::ostringstream s;
  s << key << '=' << "[";
  for (int j = 0; j < n * m; ++j) {
    s << (j ? ",[" : "[");
    for (int i = 0; i < n * m; ++i)
      s << (i ? "," : "")
        << ((2 * i < m && 2 * j < m) ? 0.0 : 0.25 + 0.75 * ((i * 7 + j * 3) % 11) / 10.0);
    s << "]";
  }
  s << "]";
  return s.str();
}

inline SystemGeometry small_geometry(const std::vector<std::string>& overrides = {}) {
  return parse_config(kSmallYaml, overrides);
}

// The model's turbulence of `g` as a simulated atmosphere: its layers, r0 and L0 (the
// configurations of the tests give no separate reconstruction layers, so this is their
// `atmosphere` section; with edited winds, the truth moves with the model).
inline AtmosphereConfig atmosphere_of(const SystemGeometry& g) {
  return {.r0_m = g.r0_m(), .outer_scale_m = g.outer_scale_m(), .layers = g.layers()};
}

}  // namespace tomo::test
