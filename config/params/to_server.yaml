# to_server: whole-body TO of one mode transition (paper section IV-C, eq. 9-10).
# Defaults are the paper's values where it gives them (T = 0.5 s, N = 50, 250 iterations).
/**:
  ros__parameters:
    service_name: solve_transition   # relative: remap or set per process (several may run)
    robot_file: ""                   # empty: config/robot/go1.yaml
    service_queue_depth: 1000        # requests (and answers) kept; one is solved at a time, the others answered BUSY
    solver: ipopt                    # sqp | ipopt | fatrop
    hessian_regularization: 0.0      # added to the Lagrangian Hessian's diagonal
    hessian: exact                   # exact | gauss-newton (drops constraint curvature: stalls on hard steps)
    horizon_s: 0.5                   # T
    knots: 50                        # N
    support_knots: 15                # first knots of a transition with the swing foot still down and bearing weight
    approach_knots: 5                # last knots of the flight straight down onto the landing point (x, y held)
    min_stance_force_n: 10.0         # every stance foot carries at least this (N): the CoP stays off the edges
    diagonal_margin_m: 0.02          # at a diagonal switch x_des stops this far inside the stance from the diagonal
    max_base_tilt_rad: 0.25          # base roll and pitch bound at every knot
    max_iterations: 250              # in all, over every attempt and clearance round
    attempts: 3                      # sampled target configurations tried before giving up
    attempt_iterations: 60           # budget of each attempt but the last
    friction_coefficient: 0.4        # mu: the controller's cone (controller.yaml); at 0.5, 3 of 6 case1 plans slipped off a bar
    gravity_mps2: 9.81
    swing_apex_height_m: 0.08
    clearance_slots: 4
    clearance_activation_m: 0.15
    clearance_rounds: 2
    landing_clearance_m: 0.003       # touch-down gap to other bars and obstacles (the next lift-off starts there)
    swing_clearance_m: 0.005         # gap to every bar, the landing bar too, but near lift-off and touch-down
    swing_clearance_knots: 3         # knots after lift-off and before touch-down without that gap
    max_stance_roll_m: 0.0           # a standing ball foot rolls across its bar at most this much per transition (0: free)
    landing_search_step_m: 0.005     # x_des moves a landing blocked by a bar or obstacle to the nearest free point (this spacing)
    warm_start_cache: 256            # last solution per edge, reused as the first attempt's initial guess
    warm_start_coparameter_digits: 4
    balance_com: true                # x_des keeps the CoM over the stance triangles
    cost_max: 1000.0                 # J_max, the contact planner's trial.cost_max too
    tolerance: 1.0e-6
    dual_tolerance: 1.0e-2
    weight_momentum: 0.1
    weight_base_position: 1.0
    weight_base_orientation: 1.0
    weight_joints: 0.1
    weight_coparameter: 1.0
    weight_force: 1.0e-5
    weight_joint_velocity: 1.0e-3
    terminal_weight_factor: 10.0
    terminal_weight_momentum: 10.0
    projection:
      max_iterations: 60
      damping: 1.0e-4
      max_step: 0.2
      tolerance_m: 1.0e-7
      sample_base_xy_std_m: 0.02
      sample_base_height_std_m: 0.01
      sample_base_angle_std_rad: 0.03
      sample_joint_std_rad: 0.05
      min_base_height_m: 0.18
      max_base_height_m: 0.40
      max_tilt_rad: 0.35
      base_tilt_weight: 100.0        # step metric: a base roll/pitch costs 100x a shift (shift, do not tilt)
