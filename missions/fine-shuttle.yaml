# A shuttle on the 0.5 m fine grid, where the optimised (Kalman + PID) scheme applies.
name: fine-shuttle
map: ../maps/fine-0.5m.yaml
seed: 11
start: {case: charger, node: CHG1}
goals: [P1, P2]
vehicle:
  speed_mps: 0.8
  slow_speed_mps: 0.25
  wheel_base_m: 0.45
  wheel_radius_mismatch: 0.01
  heading_bias_deg_per_m: 0.2
  steering_lag_s: 0.2
sensors:
  compass_noise_deg: 0.5
  odometer_noise: 0.001
  miss_prob: 0.05
control:
  scheme: auto
  pid: {kp: 4.0, ki: 0.05, kd: 5.0, unit_deflection_deg_per_m: 10, max_deflection_deg: 15}
localization:
  mismatch_threshold_m: 0.05
sim:
  dt_s: 0.02
