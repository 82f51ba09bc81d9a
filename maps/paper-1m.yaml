# The paper's case: a 1 m grid, 1 m wide roads, shelves between the aisles.
# Reflectors stand on the grid points; every node sits between four of them.
name: paper-1m
grid:
  spacing_m: 1.0
  origin: [0, 0]
road_width_m: 1.0
nodes:
  - {id: CHG1, at: [0, 0], tags: [charger]}
  - {id: P1, at: [20, 6], tags: [station]}
  - {id: P2, at: [12, 12], tags: [station]}
roads:
  - {id: main, points: [[0, 0], [30, 0]]}
  - {id: aisle, points: [[0, 3], [30, 3]], repeat: {count: 4, step: [0, 3]}}
  - {id: west, points: [[0, 0], [0, 12]]}
  - {id: east, points: [[30, 0], [30, 12]]}
obstacles:
  # shelves fill the space between neighbouring aisles, clear of the reflector rows
  - {id: rack, kind: shelf, rect: [1, 1, 29, 2], repeat: {count: 4, step: [0, 3]}}
  - {id: pillar, kind: column, polygon: [[10, -1.4], [10.4, -1.4], [10.4, -1.0], [10, -1.0]]}
  - {id: south-wall, kind: wall, rect: [-2, -2.2, 32, -2]}
references:
  - {id: COL-A1, at: [-1.5, -1.5]}
  - {id: COL-A2, at: [31.5, -1.5]}
  - {id: COL-B1, at: [-1.5, 13.5]}
reflectors:
  diameter_m: 0.08
  height_m: 0.2
  setback_m: 0.0
  omit: [[12.5, 0.5]]           # a door frame: cannot be mounted
  extra: [{id: X1, at: [31, 1]}]
lidar:
  max_range_m: 30
  min_range_m: 0.1
  resolution_deg: 0.25
  range_noise_m: 0.01
  bearing_noise_deg: 0.1
  rate_hz: 10
  mount_x_m: 0.3
interference:
  - {id: window-east, rect: [25, -2, 32, 14], false_per_scan: 2.0}
