name: elt_8lgs_narrow
description: >
  The paper's ELT MOAO case, narrow asterism: 30 m, 60x60 SH, 8 LGS at 90 km, 7 layers, 800 Hz.
  The paper does not give the asterism coordinates; from its text (LGS at 75 arcsec inner and
  150 arcsec radius) this preset puts 4 LGS on a 75 arcsec ring at 45, 135, 225, 315 deg and 4 on
  a 150 arcsec ring at 0, 90, 180, 270 deg.
telescope: {diameter_m: 30.0, central_obstruction_m: 0.0}
frame_rate_hz: 800
atmosphere:
  r0_m: 0.156          # at 500 nm
  outer_scale_m: 30.0
  layers:              # the paper's 7-layer profile (Table "setting")
    - {altitude_m: 16000, cn2_fraction: 0.0826, wind_speed_ms: 7.0,  wind_direction_deg: 0}
    - {altitude_m: 8000,  cn2_fraction: 0.0684, wind_speed_ms: 33.0, wind_direction_deg: 45}
    - {altitude_m: 4000,  cn2_fraction: 0.0869, wind_speed_ms: 19.7, wind_direction_deg: 90}
    - {altitude_m: 2000,  cn2_fraction: 0.0372, wind_speed_ms: 11.6, wind_direction_deg: 135}
    - {altitude_m: 1000,  cn2_fraction: 0.0325, wind_speed_ms: 9.0,  wind_direction_deg: 180}
    - {altitude_m: 500,   cn2_fraction: 0.0963, wind_speed_ms: 8.0,  wind_direction_deg: 225}
    - {altitude_m: 0,     cn2_fraction: 0.5960, wind_speed_ms: 7.0,  wind_direction_deg: 270}
wfs_defaults:
  subapertures: 60     # 0.5 m subapertures
  valid_threshold: 0.5
  range_m: 90000       # sodium LGS
  # The paper's detector (700 e- per subaperture, 3 e- read noise) and its sodium layer (a
  # Gaussian at 88 km of 5 km half width, truncated there), launched from the pupil's centre:
  # each subaperture's spot is elongated towards the centre, up to 1.1 arcsec rms at the edge
  # (docs/physics.md, "Elongated LGS spots"). The pixels and window are not in the paper:
  # 6 x 6 pixels of 0.75 arcsec hold 97% of the longest spot.
  noise:
    photons: 700
    read_noise_e: 3
    spot_fwhm_arcsec: 1.0
    pixel_scale_arcsec: 0.75
    window_pixels: 6
    elongation: {sodium_altitude_km: 88, sodium_half_width_km: 5, launch_x_m: 0, launch_y_m: 0}
wfs:
  - ring: {count: 4, radius_arcsec: 75, angle0_deg: 45}
  - ring: {count: 4, radius_arcsec: 150, angle0_deg: 0}
science:               # centre, mid-field and edge of the 10 arcmin field, along 30 deg
  - {x_arcsec: 0, y_arcsec: 0}
  - {radius_arcsec: 150, angle_deg: 30}
  - {radius_arcsec: 300, angle_deg: 30}
time_offsets: {dt_s: [0.05]}
reconstruction: {oversampling: 1}
