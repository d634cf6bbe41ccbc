name: analytic_3ngs
description: >
  The paper's analytic model (Section 2.C): 30 m, 1 m subapertures, 3 NGS on a 200 arcsec ring,
  3 layers, one previous step at dt = 50 ms, white slope noise of 5 nm of optical path across a
  1 m subaperture (5e-9 rad rms per slope; the paper does not give its noise level).
telescope: {diameter_m: 30.0, central_obstruction_m: 0.0}
frame_rate_hz: 1000
atmosphere:
  r0_m: 0.156
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 0,     cn2_fraction: 0.50, wind_speed_ms: 5.0,  wind_direction_deg: 90}
    - {altitude_m: 5000,  cn2_fraction: 0.25, wind_speed_ms: 10.0, wind_direction_deg: 0}
    - {altitude_m: 10000, cn2_fraction: 0.25, wind_speed_ms: 20.0, wind_direction_deg: 0}
wfs_defaults:
  subapertures: 30
  noise: {sigma_rad: 5.0e-9}
wfs:
  - ring: {count: 3, radius_arcsec: 200, angle0_deg: 90}
science:
  - {x_arcsec: 0, y_arcsec: 0}
time_offsets: {dt_s: [0.05]}
reconstruction: {oversampling: 1}
