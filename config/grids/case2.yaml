# Case study 2 (paper section VI-B): one tall obstacle between start and goal.
version: 1
name: case2_tall_obstacle
frame_id: map
bar_diameter: 0.0127
lattice:
  origin: [0.0, 0.0, 0.0]
  along_x: {count: 11, spacing: 0.15, length: 2.0, z: 0.0}
  along_y: {count: 14, spacing: 0.15, length: 1.5, z: 0.0127}
obstacles:
  - {id: 0, center: [1.0, 0.75, 0.5], size: [0.30, 0.50, 1.0], yaw: 0.0}   # a pillar
start: {x: 0.45, y: 0.75, yaw: 0.0}   # feet clear of the cross bars
goal:  {x: 1.65, y: 0.75, yaw: 0.0}
