# A large distribution centre written compactly with `repeat`: 64 aisles of 120 m in two
# blocks of shelving, three cross aisles and a main road along the docks (about 8.4 km of
# road, over 15,000 reflectors).
name: distribution-centre
grid:
  spacing_m: 1.0
road_width_m: 1.0
nodes:
  - {id: CHG1, at: [0, 0], tags: [charger]}
  - {id: CHG2, at: [120, 0], tags: [charger]}
  - {id: DOCK1, at: [30, 0], tags: [station]}
  - {id: DOCK2, at: [90, 0], tags: [station]}
  - {id: PICK-A, at: [45, 96], tags: [station]}
  - {id: PICK-B, at: [100, 150], tags: [station]}
roads:
  - {id: dock-road, points: [[0, 0], [120, 0]]}
  - {id: aisle, points: [[0, 3], [120, 3]], repeat: {count: 64, step: [0, 3]}}
  - {id: cross-west, points: [[0, 0], [0, 192]]}
  - {id: cross-mid, points: [[60, 0], [60, 192]]}
  - {id: cross-east, points: [[120, 0], [120, 192]]}
obstacles:
  - {id: rack-w, kind: shelf, rect: [1, 1, 59, 2], repeat: {count: 64, step: [0, 3]}}
  - {id: rack-e, kind: shelf, rect: [61, 1, 119, 2], repeat: {count: 64, step: [0, 3]}}
  - {id: dock-column, kind: column, rect: [9.8, -2.2, 10.2, -1.8], repeat: {count: 12, step: [10, 0]}}
  - {id: north-wall, kind: wall, rect: [-3, 194, 123, 194.3]}
  - {id: south-wall, kind: wall, rect: [-3, -4.3, 123, -4]}
references:                 # survey marks: dock columns, and uprights on the south face of every rack
  - {id: COL-1, at: [10, -2]}
  - {id: COL-6, at: [60, -2]}
  - {id: COL-12, at: [120, -2]}
  - {id: UP-W1, at: [1, 1], repeat: {count: 64, step: [0, 3]}}
  - {id: UP-W30, at: [30, 1], repeat: {count: 64, step: [0, 3]}}
  - {id: UP-W59, at: [59, 1], repeat: {count: 64, step: [0, 3]}}
  - {id: UP-E61, at: [61, 1], repeat: {count: 64, step: [0, 3]}}
  - {id: UP-E90, at: [90, 1], repeat: {count: 64, step: [0, 3]}}
  - {id: UP-E119, at: [119, 1], repeat: {count: 64, step: [0, 3]}}
reflectors:
  diameter_m: 0.08
lidar:
  max_range_m: 30
interference:
  - {id: dock-doors, rect: [0, -4, 120, -1], false_per_scan: 1.0}
