# Discrete planner parameters (paper sections IV-A, IV-B): reachability fit, mode graph, A*.
# ROS 2 parameter-file form, so that a node can take it with --params-file; core code reads
# it with rebar_planner.core.search.load_search_parameters().
/**:
  ros__parameters:
    reachability:
      epsilon_m: 0.01              # paper: samples within 1 cm of the ground are kept
      samples_per_leg: 40000       # uniform joint samples per leg
      coverage: 0.99               # the superquadric encloses >= 99 % of the kept samples
      exponent_bounds: [1.0, 8.0]  # bounds on the superquadric exponents a, b
      seed: 0
      outliers:
        lateral_margin_m: 0.03        # a foot stays this far on its own side of the body centre line
        longitudinal_margin_m: 0.05   # ... and in its own (front / rear) half of the body
        min_knee_height_m: 0.03       # knee above the ground
        max_extension_fraction: 0.75  # hip-to-foot distance / longest sampled one
    mode_graph:
      footfall_sequence: [RL, FL, RR, FR]
      slice_width_m: 0.05          # coparameter slice length along a bar
      goal_tolerance_m: 0.05       # goal: nominal CoM within this (xy) of the goal CoM
      distinct_stance_bars: true   # a landing foot does not share a bar with the other stance feet
      max_com_step_m: 0.15         # a transition moves the nominal CoM at most this far
      min_foot_separation_m: 0.12  # a landing foot keeps this far (xy) from the feet on the ground
      min_front_rear_gap_m: 0.2    # at touch-down, front feet stay this far ahead of the rear feet
      min_left_right_gap_m: 0.15   # ... and left feet this far left of the right feet
      max_yaw_step_rad: 0.25       # the fitted torso yaw turns at most this much per transition
      max_heading_offset_rad: 0.35 # ... and stays this close to the arc from the start yaw to the goal yaw (ours)
      min_bar_clearance_m: 0.005   # a foothold's foot sphere keeps this far from every other bar (crossings)
      min_obstacle_clearance_m: 0.003  # ... and this far from every obstacle: no footholds under one (ours)
      start_slide_m: 0.01          # a given start foothold near a crossing slides along its bar up to this (ours)
    search:
      w_D: 0.2                     # experience distribution weight (ours: D reaches ~1 after failures)
      w_d: 1.0                     # CoM distance weight, per m
      w_tau: 1.0                   # torso path deviation weight, per m
      heuristic_weight: 3.0        # epsilon: lead cost <= epsilon * optimal; 1.0 = exact A* (slow on full grids)
      field_resolution_m: 0.025    # torso cost-to-go grid cell
      max_expansions: 50000
      time_budget_s: 10.0
