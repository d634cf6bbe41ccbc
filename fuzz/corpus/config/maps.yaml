name: maps
telescope: {diameter_m: 8.0, central_obstruction_m: 1.0}
frame_rate_hz: 250
atmosphere:
  r0_m: 0.12
  outer_scale_m: 25
  layers:
    - {altitude_m: 0, cn2_fraction: 0.6, wind_x_ms: 3, wind_y_ms: -2}
    - {altitude_m: 9000, cn2_fraction: 0.4, wind_speed_ms: 20, wind_direction_deg: 45}
wfs_defaults:
  subapertures: 8
  valid_threshold: 0.3
  noise: {photons: 500, read_noise_e: 2, spot_fwhm_arcsec: 0.8, pixel_scale_arcsec: 0.4, window_pixels: 8}
wfs:
  - {ring: {count: 3, radius_arcsec: 60, angle0_deg: 15}, valid_subapertures: 8x8:1:5}
  - {x_rad: 0, y_rad: 0, range_m: 90000, pupil_amplitude: 32x32:0.5:7, slope_order: xyxy}
  - {radius_arcsec: 30, valid_subapertures: ["00111100", "01111110", "11111111", "11100111", "11100111", "11111111", "01111110", "00111100"]}
science:
  - {ring: {count: 4, radius_arcsec: 30}}
time_offsets: {count: 2, dt_max_s: 0.02}
reconstruction: {oversampling: 2, epsilon: 1e-3, cone_coordinates: auto, layers: [{altitude_m: 0, cn2_fraction: 0.5}, {altitude_m: 5000, cn2_fraction: 0.5}]}
