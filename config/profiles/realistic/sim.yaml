# Realistic profile, simulator (rebar demo --params realistic): only what differs from config/params/sim.yaml.
# A Go1 as it is: rubber ball feet rigidly on the calves, datasheet-like sensor noise, a few ms of latency.
/**:
  ros__parameters:
    foot_joint: fixed             # the URDF's rigid sphere: it rolls with its calf (r x angle across a bar)
    rolling_friction_m: 0.0005    # rubber ball on steel: rolling resistance coefficient ~0.025 x r (0.02 m)
    friction: 0.6                 # rubber on steel rebar, within 0.5-0.8
    latency_s: 0.003              # command + state round trip
    noise_joint_position_rad: 0.001
    noise_joint_velocity_rad_s: 0.05
    noise_gyro_rad_s: 0.01
    noise_accelerometer_m_s2: 0.1
    noise_orientation_rad: 0.005
    noise_mocap_position_m: 0.001
    noise_mocap_orientation_rad: 0.005
