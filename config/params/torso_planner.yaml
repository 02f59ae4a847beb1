# Torso planner node (paper section VI-B): A* over points along the bars.
/**:
  ros__parameters:
    point_spacing_m: 0.05          # points sampled along each bar
    tau_m: 0.15                    # paper: edges join points closer than tau = 0.15 m
    tall_obstacle_height_m: 0.15   # obstacles taller than this block the torso
    body_half_width_m: 0.15        # tall obstacles inflated by the body footprint half-width
    influence_m: 0.3               # edge weights grow within this clearance of an obstacle
    proximity_gain: 2.0            # growth at zero clearance from a tall obstacle
    low_obstacle_gain: 0.2         # growth at zero clearance from a foot-level obstacle
