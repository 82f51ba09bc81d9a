# A tiny site for the survey golden files: an L of two roads, one shelf, one column,
# two wall marks to measure from, a charger, one spot left empty and one extra pole.
name: survey-mini
grid:
  spacing_m: 1.0
road_width_m: 1.0
nodes:
  - {id: CHG1, at: [0, 0], tags: [charger]}
  - {id: P1, at: [4, 3], tags: [station]}
roads:
  - {id: main, points: [[0, 0], [5, 0]]}
  - {id: spur, points: [[4, 0], [4, 3]]}
obstacles:
  - {id: shelf, kind: shelf, rect: [0.7, 1, 3.3, 2]}
  - {id: col, kind: column, rect: [5.8, 1.2, 6.2, 1.6]}
references:
  - {id: MARK-W, at: [-1.5, -1.5]}
  - {id: MARK-E, at: [6.5, -1.5]}
reflectors:
  diameter_m: 0.08
  height_m: 0.25
  omit: [[2.5, -0.5]]
  extra: [{id: X1, at: [6, 0.5]}]
lidar:
  max_range_m: 20
