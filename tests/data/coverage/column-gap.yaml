# One straight road with a short lidar range: a column standing between the road and the left
# reflector row hides the reflectors behind it, which leaves an "ahead" gap in both directions.
name: column-gap
grid:
  spacing_m: 1.0
road_width_m: 1.0
roads:
  - {id: main, points: [[0, 0], [10, 0]]}
obstacles:
  - {id: col, kind: column, rect: [4.6, 0.6, 5.4, 0.85]}
reflectors:
  diameter_m: 0.08
  setback_m: 0.5
lidar:
  max_range_m: 1.6
  min_range_m: 0.1
  resolution_deg: 0.25
  range_noise_m: 0.01
  bearing_noise_deg: 0.1
  mount_x_m: 0.3
