# A picking run on the paper's 1 m grid: leave the charger, visit two stations, come home.
name: pick-run
map: ../maps/paper-1m.yaml
seed: 7
start: {case: charger, node: CHG1}
goals: [P1, P2, CHG1]
vehicle:
  speed_mps: 1.0
  slow_speed_mps: 0.3
  wheel_base_m: 0.5
  wheel_radius_mismatch: 0.01
  heading_bias_deg_per_m: 0.2
  steering_lag_s: 0.2
  initial_offset_m: 0.0
sensors:
  compass_noise_deg: 0.5
  compass_bias_deg: 0.0
  gyro_bias_deg_s: 0.0
  odometer_noise: 0.001
  miss_prob: 0.1
control:
  scheme: auto
  limit: {gain_deg_per_m: 10, deadband_m: 0.03}
  pid: {kp: 4.0, ki: 0.05, kd: 5.0, unit_deflection_deg_per_m: 10, max_deflection_deg: 15}   # used with --scheme pid
localization:
  mismatch_threshold_m: 0.05
sim:
  dt_s: 0.02
