name: small
description: >
  A small case for tests and quick checks: 4 m, 4x4 SH, 2 NGS and 1 LGS at 20 km, 2 layers,
  one previous step of 3 frames with wind.
telescope: {diameter_m: 4.0, central_obstruction_m: 0.0}
frame_rate_hz: 100
atmosphere:
  r0_m: 0.15
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0,    cn2_fraction: 0.7, wind_speed_ms: 5.0,  wind_direction_deg: 30}
    - {altitude_m: 6000, cn2_fraction: 0.3, wind_speed_ms: 12.0, wind_direction_deg: 200}
wfs_defaults:
  subapertures: 4
  noise: {sigma_rad: 1.0e-7}
wfs:
  - {radius_arcsec: 20, angle_deg: 10}
  - {radius_arcsec: 20, angle_deg: 190}
  - {x_arcsec: 3, y_arcsec: -7, range_m: 20000}
science:
  - {x_arcsec: 0, y_arcsec: 0}
time_offsets: {dt_s: [0.03]}
reconstruction: {oversampling: 1}
