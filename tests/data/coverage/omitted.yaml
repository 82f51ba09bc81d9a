# A plain road where two neighbouring reflectors of the left row cannot be mounted: with a short
# range the lidar then sees fewer than two reflectors ahead over a stretch.
name: omitted
grid:
  spacing_m: 1.0
road_width_m: 1.0
nodes:
  - {id: HOME, at: [0, 0], tags: [charger]}
roads:
  - {id: main, points: [[0, 0], [8, 0]]}
reflectors:
  diameter_m: 0.08
  omit: [[3.5, 0.5], [4.5, 0.5], [3.5, -0.5]]
lidar:
  max_range_m: 1.5
  min_range_m: 0.1
  mount_x_m: 0.3
