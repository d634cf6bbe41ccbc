name: raven
description: >
  RAVEN on Subaru (the paper's Section 5): 8 m, 10x10 SH, 3 NGS on a 60 arcsec ring and one
  on-axis LGS at 90 km, the expected 3-layer profile, 250 Hz, multi time-step dt = 0.1 s.
  Slope noise is not in the paper: 0.05 arcsec rms (2.4e-7 rad) is assumed.
telescope: {diameter_m: 8.0, central_obstruction_m: 0.0}
frame_rate_hz: 250
atmosphere:
  r0_m: 0.156
  outer_scale_m: 30.0
  layers:
    - {altitude_m: 10500, cn2_fraction: 0.180, wind_speed_ms: 17.0, wind_direction_deg: 0}
    - {altitude_m: 5500,  cn2_fraction: 0.224, wind_speed_ms: 6.0,  wind_direction_deg: 0}
    - {altitude_m: 0,     cn2_fraction: 0.596, wind_speed_ms: 5.68, wind_direction_deg: 90}
wfs_defaults:
  subapertures: 10
  noise: {sigma_rad: 2.4e-7}
wfs:
  - ring: {count: 3, radius_arcsec: 60, angle0_deg: 90}
  - {x_arcsec: 0, y_arcsec: 0, range_m: 90000}
science:
  - {x_arcsec: 0, y_arcsec: 0}
  - {x_arcsec: 30, y_arcsec: 0}
time_offsets: {dt_s: [0.1]}
reconstruction: {oversampling: 1}
