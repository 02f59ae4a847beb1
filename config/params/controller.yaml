# Controller node (rebar_planner/nodes/controller.py): estimator, 100 Hz MPC, 500 Hz WBC.
# Defaults live in the core dataclasses (core/control/*.py); this file repeats them for editing.
/**:
  ros__parameters:
    robot_file: ""                # empty: config/robot/go1.yaml
    use_sim_time: true
    tf_period_s: 0.02             # s: /tf of the estimated robot (0: no /tf, /tf_static, /robot_description)
    world_frame: "map"            # /tf_static puts the estimate's odom frame here (identity)
    mpc_period_s: 0.01
    wbc_period_s: 0.002
    state_timeout_s: 0.02
    state_timeout_wall_s: 1.0     # wall s without a state: safe stop (STATE_STALE) also when sim time stops with the sim
    safe_stop_kp: 0.0
    safe_stop_kd: 2.0
    stand_up_s: 1.0
    fallback_kp: 20.0
    fallback_kd: 1.0
    max_reference_friction: 0.5   # MPC/WBC friction cones widen to the reference's use + headroom, up to this
    reference_friction_headroom: 0.0
    fall_height_drop_m: 0.08      # fall: base this far below the reference's base height (.inf: off)
    fall_tilt_rad: 0.6            # fall: base z-axis this far from the reference's
    fall_position_error_m: 0.15   # fall: base this far from the reference's base position
    slip_distance_m: 0.015        # slip: a settled stance foot this far from where it stood (.inf: off)
    slip_settle_s: 0.05           # stance time before a foot's position is taken as where it stands
    safe_stance_swing_s: 0.3      # after a slip, each swinging foot is put down within this
    safe_stance_swing_height_m: 0.02
    mpc:
      horizon_steps: 10
      step_dt_s: 0.02
      friction: 0.4                 # cone of the friction polygon (friction_sides) inscribed in it
      friction_sides: 4             # the TO's own pyramid
      min_normal_force_n: 1.0
      max_normal_force_n: 150.0
      weight_orientation: [50.0, 50.0, 20.0]
      weight_position: [200.0, 200.0, 300.0]
      weight_angular_velocity: [1.0, 1.0, 1.0]
      weight_velocity: [10.0, 10.0, 10.0]
      weight_force: 0.0001
      max_iterations: 100
      eps_abs: 1.0e-06
    wbc:
      friction: 0.4
      friction_sides: 8
      min_normal_force_n: 0.0
      max_normal_force_n: 200.0
      kp_base_position: 400.0
      kd_base_position: 40.0
      kp_base_orientation: 400.0
      kd_base_orientation: 40.0
      kp_swing: 2500.0
      kd_swing: 100.0
      kp_stance: 900.0
      kd_stance: 60.0
      stance_pull_limit_m: 0.01
      kp_posture: 100.0
      kd_posture: 20.0
      weight_swing: 100.0
      weight_base: 1.0
      weight_force: 0.001
      weight_posture: 0.001
      weight_regularisation: 1.0e-06
      weight_contact_slack: 10000.0 # weighted: on the stance feet's acceleration rows, nearly hard, never infeasible
      joint_kp_stance: 0.0
      joint_kd_stance: 1.0
      joint_kp_swing: 10.0
      joint_kd_swing: 1.0
      base_frame: "base"
      rolling_contact: false
      joint_friction_compensation: 1.0
      friction_velocity_scale_rad_s: 0.05
      max_iterations: 200
      eps_abs: 1.0e-06
      hierarchy: "strict"           # strict priorities (core/control/hqp.py); "weighted": the one weighted QP
      rank_tolerance: 1.0e-09       # strict: relative singular value of a null direction
      level_max_iterations: 30      # strict: proxsuite's, per level QP
      primal_infeasibility_eps: 1.0e-08  # strict: proxsuite's, for the level QPs
      max_contact_slack_m_s2: 10.0  # strict: a larger least slack of the stance feet is an infeasible tick
    estimator:
      use_motion_capture: true      # false: the kinematic-inertial EKF (IMU + legs), motion capture at the start only
      mocap_orientation_gain: 0.05
      mocap_position_gain: 0.2
      kinematic_velocity_gain: 0.3
      mocap_velocity_gain: 0.05
      max_dt_s: 0.05
      rolling_contact: false
      ekf_accelerometer_noise_m_s2: 0.1   # EKF sensor noise: the realistic profile's datasheet levels
      ekf_orientation_noise_rad: 0.005
      ekf_gyro_noise_rad_s: 0.01
      ekf_joint_position_noise_rad: 0.001
      ekf_joint_velocity_noise_rad_s: 0.05
      ekf_stance_foot_drift_m_sqrt_s: 0.002
      ekf_stance_foot_speed_m_s: 0.05
      ekf_swing_foot_drift_m_sqrt_s: 10.0
      ekf_slip_velocity_chi2: 16.3  # a standing foot beyond this gate slips: re-anchored, not believed
      ekf_slip_offset_chi2: 16.3
      ekf_initial_position_noise_m: 0.001
      ekf_initial_velocity_noise_m_s: 0.05
