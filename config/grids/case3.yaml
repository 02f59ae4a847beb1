# Case study 3 (paper section VI-C): a construction site. Tall pillars, a low barrier
# across the mat, and debris on one side.
version: 1
name: case3_construction_site
frame_id: map
bar_diameter: 0.0127
lattice:
  origin: [0.0, 0.0, 0.0]
  along_x: {count: 13, spacing: 0.15, length: 2.4, z: 0.0}
  along_y: {count: 17, spacing: 0.15, length: 1.8, z: 0.0127}
obstacles:
  - {id: 0, center: [0.80, 1.35, 0.6], size: [0.25, 0.25, 1.2], yaw: 0.0}     # pillar
  - {id: 1, center: [1.60, 0.45, 0.6], size: [0.25, 0.25, 1.2], yaw: 0.0}     # pillar
  - {id: 2, center: [1.20, 0.90, 0.03], size: [0.03, 1.40, 0.06], yaw: 0.0}   # low barrier across the mat
  - {id: 3, center: [0.55, 0.35, 0.03], size: [0.08, 0.06, 0.06], yaw: 0.5}   # debris
  - {id: 4, center: [0.75, 0.25, 0.025], size: [0.06, 0.08, 0.05], yaw: 1.1}  # debris
  - {id: 5, center: [0.95, 0.40, 0.03], size: [0.07, 0.07, 0.06], yaw: 0.3}   # debris
start: {x: 0.45, y: 0.90, yaw: 0.0}   # feet clear of the cross bars
goal:  {x: 2.10, y: 0.90, yaw: 0.0}
