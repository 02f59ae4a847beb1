# Robot description for the planner, the TO and the controller (docs/parameters.md).
# Any URDF with four feet works: change the urdf path and the frame names.
name: go1
# "example-robot-data:" resolves inside the installed PyPI package example-robot-data.
urdf: example-robot-data:robots/go1_description/urdf/go1.urdf
legs: [FL, FR, RL, RR]            # leg order everywhere
foot_frames: {FL: FL_foot, FR: FR_foot, RL: RL_foot, RR: RR_foot}
hip_frames: {FL: FL_thigh, FR: FR_thigh, RL: RL_thigh, RR: RR_thigh}
foot_radius: 0.02                 # m, contact sphere at the foot frame
nominal_joint_positions: [0.0, 0.8, -1.6]   # rad, hip / thigh / calf of every leg at the nominal stance
