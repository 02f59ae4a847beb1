# recorder node (rebar_planner/nodes/recorder.py): what to record and how the bag is stored.
/**:
  ros__parameters:
    bag_path: ""                 # "" -> ./rosbag2_YYYY_MM_DD-HH_MM_SS, like ros2 bag record
    topics:                      # every topic of the project, relative to the recorder's namespace; those that appear later are picked up
      - rebar_grid
      - rebar_grid/markers
      - torso_path
      - contact_plan
      - contact_plan/markers
      - whole_body_trajectory
      - joint_states
      - imu
      - odom
      - joint_command
      - /clock
      - trial_report
      - tf
      - tf_static
      - robot_description
      - diagnostics
    all_topics: false            # true: record every topic that has a publisher
    discovery_period_s: 0.1      # s, graph polling for new topics
    flush_period_s: 1.0          # s, at most this much data is lost if the recorder is killed
    subscription_depth: 100
    compression: zstd            # chunk compression: zstd, lz4 or none
    chunk_size_bytes: 786432     # 768 KiB, libmcap's default
    max_bagfile_size_bytes: 0    # split when a file reaches this size (0: never)
    max_bagfile_duration_s: 0.0  # split when a file spans longer than this (0: never)
    custom_data: [""]            # "key=value" entries stored in the bag's metadata; empty entries ignored
