# MuJoCo simulator node (rebar_planner/nodes/sim.py); defaults in core/sim/parameters.py.
/**:
  ros__parameters:
    robot_file: ""                # empty: config/robot/go1.yaml
    lockstep: true                # advance one control period per JointCommand (its step field)
    real_time_factor: 1.0         # real-time mode only
    # reset_configuration: [x, y, z, qx, qy, qz, qw, 12 joints]: where ~/reset puts the robot (set at run
    # time by the execution, from a plan's first knot); unset or empty: the stance at the grid's start.
    timestep_s: 0.001
    control_period_s: 0.002
    friction: 0.6
    torsional_friction_m: 0.005
    rolling_friction_m: 0.02      # rolling resistance length, only with foot_condim 6
    foot_condim: 6                # sliding + torsional + rolling friction
    foot_joint: ball              # ball: the sphere turns on a damped joint at its centre, the contact holds
                                  # while the calf turns; fixed: the URDF's rigid sphere, it rolls with the calf
    foot_joint_damping_n_m_s_rad: 0.01
    foot_joint_armature_kg_m2: 1.0e-05
    contact_time_constant_s: 0.004
    contact_dmin: 0.9
    contact_dmax: 0.95
    contact_width_m: 0.001
    impratio: 10.0
    noslip_iterations: 2
    floor_gap_m: 0.0
    seed: 0
    noise_joint_position_rad: 0.0
    noise_joint_velocity_rad_s: 0.0
    noise_gyro_rad_s: 0.0
    noise_accelerometer_m_s2: 0.0
    noise_orientation_rad: 0.0
    noise_mocap_position_m: 0.0
    noise_mocap_orientation_rad: 0.0
    latency_s: 0.0                # command + state transport delay, one round-trip figure: a joint command takes
                                  # effect this much sim time after it arrives (a multiple of timestep_s)
    base_mass_scale: 1.0          # model mismatch: the MuJoCo trunk's mass times this (the controller keeps the URDF's)
    base_inertia_scale: 1.0       # and its rotational inertia times this
    payload_kg: 0.0               # a point mass welded to the trunk (no collision), unknown to the controller
    payload_position_m: [0.0, 0.0, 0.0]   # where, in the trunk frame; write floats (0.1, not 0): a double array
    command_timeout_s: 0.1        # sim s: once commanded, no new joint command for this long (a dead controller)
                                  # puts the joint drivers on damping only; 0: off (lockstep steps only on commands)
    command_timeout_kd_n_m_s_rad: 2.0   # that damping, no stiffness, no feed-forward effort
