# contact_planner node (rebar_planner/nodes/contact_planner.py): every parameter is declared (ros2 param
# describe); the search group and the per-request settings (plan_*, reuse_stored_plans, input_timeout) are
# live (ros2 param set), the rest is read at start-up (read-only). Core code reads the
# groups with rebar_planner.core.params_file (load_search_parameters, ExperienceParameters.from_yaml).
/**:
  ros__parameters:
    robot_file: ""                # "" -> config/robot/go1.yaml
    experience_db: ""             # "" -> ~/.local/share/rebar_planner/experience.sqlite
    reachability_cache_dir: ""    # "" -> ~/.cache/rebar_planner
    plan_timeout: 600.0           # s, PlanTraversal budget when the request gives 0
    plan_attempts: 3              # trials one PlanTraversal may run
    plan_transition_attempts: 3   # TO solves (fresh seeds) a PlanTraversal tries per transition; accumulation: 1
    reuse_stored_plans: true      # answer with the best plan a trial took to the same goal; false: always re-plan
    solver: ""                    # TO method asked of the servers: sqp, ipopt, fatrop; "" = theirs
    server_discovery_timeout: 30.0  # s to wait for a SolveTransition server
    transition_timeout: 300.0     # s, one SolveTransition call (BUSY answers and lost servers are retried within it)
    transition_retry_backoff_s: 0.1     # s, first wait when every TO server answered BUSY
    transition_retry_backoff_max_s: 2.0 # s, the waits double up to this
    service_queue_depth: 1000     # requests (and answers) /plan and /accumulate_experience keep: a burst is not dropped
    input_timeout: 10.0           # s a request waits for a grid or torso path still on its way
    experience_db_max_mb: 0.0     # MB the experience store may grow to (0: no cap); a trial beyond it fails as on a
                                  # full disk: answered STORE_ERROR (or the action aborted), nothing of it kept
    trial:
      cost_max: 1000.0            # J_max: a transition cost above it ends the trial (the TO's cost_max too)
    # Experience (paper section V). The paper fixes the form of the penalty map and the RBFs and the uniform
    # prior 0.01; w1, w2, w3 and sigma are not given there: these values are ours.
    experience:
      # penalty delta = w1 * tanh(w2 * J + w3) (eq. 10); J = inf gives w1
      penalty_w1: 1.0
      penalty_w2: 0.01
      penalty_w3: 0.1
      # RBF standard deviation, in coparameter units of z = (chi_i, chi_i+1) (eq. 11)
      rbf_sigma: 0.02              # 0.05: a success spread to untried nearby footholds, and leads wandered onto them
      # mean penalty an RBF weight is measured against before any attempt (eq. 12)
      initial_mean_penalty: 0.5
      # prior of D: "uniform" (uniform_prior everywhere) or "obstacle" (proximity to obstacles)
      prior: obstacle              # the paper: a uniform prior found no path in 500 trials, this one did
      uniform_prior: 0.01
      obstacle_prior_scale: 0.5
      obstacle_prior_range_m: 0.10
      foot_radius_m: 0.02
      clearance_resolution_m: 0.01
    # Discrete planner (paper sections IV-A, IV-B): reachability fit, mode graph, A*.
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
