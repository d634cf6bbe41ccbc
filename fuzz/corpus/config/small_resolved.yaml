# resolved: every override applied, every default filled in
name: small
telescope: {diameter_m: 4, central_obstruction_m: 0}
frame_rate_hz: 100
atmosphere:
  r0_m: 0.14999999999999999
  outer_scale_m: 30
  layers:
    - {altitude_m: 0, cn2_fraction: 0.69999999999999996, wind_x_ms: 4.3301270189221936, wind_y_ms: 2.4999999999999996}
    - {altitude_m: 6000, cn2_fraction: 0.29999999999999999, wind_x_ms: -11.276311449430901, wind_y_ms: -4.1042417199080239}
wfs:
  - {x_rad: 9.5489654384611853e-05, y_rad: 1.683740244653344e-05, subapertures: 4, valid_threshold: 0.5, noise: {sigma_rad: 9.9999999999999995e-08}}
  - {x_rad: -9.5489654384611853e-05, y_rad: -1.6837402446533453e-05, subapertures: 4, valid_threshold: 0.5, noise: {sigma_rad: 9.9999999999999995e-08}}
  - {x_rad: 1.454441043328608e-05, y_rad: -3.3936957677667516e-05, range_m: 20000, subapertures: 4, valid_threshold: 0.5, noise: {sigma_rad: 9.9999999999999995e-08}}
science:
  - {x_rad: 0, y_rad: 0}
time_offsets: {dt_s: [0.029999999999999999]}
reconstruction:
  oversampling: 1
  epsilon: 0.0001
  cone_coordinates: false
  layers:
    - {altitude_m: 0, cn2_fraction: 0.69999999999999996, wind_x_ms: 4.3301270189221936, wind_y_ms: 2.4999999999999996}
    - {altitude_m: 6000, cn2_fraction: 0.29999999999999999, wind_x_ms: -11.276311449430901, wind_y_ms: -4.1042417199080239}
