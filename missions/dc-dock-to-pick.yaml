# The large distribution centre (over 15,000 reflectors): from the charger along the dock road,
# past the sunlit dock doors, to a dock, then up the middle cross aisle into a picking aisle.
name: dc-dock-to-pick
map: ../maps/distribution-centre.yaml
seed: 3
start: {case: charger, node: CHG1}
goals: [DOCK1, PICK-A]
vehicle:
  speed_mps: 1.0
  slow_speed_mps: 0.3
  accel_mps2: 0.6
  wheel_base_m: 0.6
  wheel_radius_mismatch: 0.01
  heading_bias_deg_per_m: 0.2
  steering_lag_s: 0.25
sensors:
  compass_noise_deg: 0.5
  odometer_noise: 0.001
  miss_prob: 0.05
control:
  scheme: auto
  limit: {gain_deg_per_m: 10, deadband_m: 0.03}
localization:
  mismatch_threshold_m: 0.05
disturbance:
  sunlight_scale: 1.0
sim:
  dt_s: 0.02
