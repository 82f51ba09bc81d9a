# A fine grid: nodes every 0.5 m on 1 m wide roads. Reflectors stand 0.5 m either side of
# the centre line, 0.5 m apart along it; where roads cross, spots inside the other road's
# corridor are dropped, so crossings are not calibration nodes. The optimised (PID) scheme
# is the one for grids this fine.
name: fine-0.5m
grid:
  spacing_m: 0.5
road_width_m: 1.0
nodes:
  - {id: CHG1, at: [0, 2], tags: [charger]}
  - {id: P1, at: [10, 4], tags: [station]}
  - {id: P2, at: [5, 8], tags: [station]}
roads:
  - {id: west, points: [[0, 0], [0, 8]]}
  - {id: aisle, points: [[0, 0], [12, 0]], repeat: {count: 3, step: [0, 4]}}
  - {id: east, points: [[12, 0], [12, 8]]}
obstacles:
  - {id: rack, kind: shelf, rect: [1, 1, 11, 3], repeat: {count: 2, step: [0, 4]}}
  - {id: column, kind: column, rect: [6.0, -1.2, 6.4, -0.8]}
reflectors:
  diameter_m: 0.05
  setback_m: 0.0
lidar:
  max_range_m: 20
  resolution_deg: 0.25
  range_noise_m: 0.005
  bearing_noise_deg: 0.05
  rate_hz: 15
  mount_x_m: 0.25
