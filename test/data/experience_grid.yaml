# The original case-1 layout, kept fixed for the experience tests (they name its obstacle positions).
version: 1
name: experience_test_grid
frame_id: map
bar_diameter: 0.0127
lattice:
  origin: [0.0, 0.0, 0.0]
  along_x: {count: 11, spacing: 0.15, length: 2.0, z: 0.0}
  along_y: {count: 14, spacing: 0.15, length: 1.5, z: 0.0127}
obstacles:
  - {id: 0, center: [0.68, 0.62, 0.04], size: [0.08, 0.08, 0.08], yaw: 0.0}
  - {id: 1, center: [0.98, 0.88, 0.03], size: [0.10, 0.06, 0.06], yaw: 0.4}
  - {id: 2, center: [1.28, 0.60, 0.04], size: [0.06, 0.10, 0.08], yaw: 0.0}
  - {id: 3, center: [0.52, 0.90, 0.03], size: [0.06, 0.06, 0.06], yaw: 0.8}
  - {id: 4, center: [1.12, 0.70, 0.025], size: [0.07, 0.07, 0.05], yaw: 0.2}
start: {x: 0.35, y: 0.75, yaw: 0.0}
goal:  {x: 1.65, y: 0.75, yaw: 0.0}
