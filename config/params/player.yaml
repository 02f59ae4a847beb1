# player node (rebar_planner/nodes/player.py): replay a bag with its recorded timing.
/**:
  ros__parameters:
    bag_path: ""                      # required: the bag directory (or one .mcap file)
    rate: 1.0                         # playback speed factor
    loop: false
    start_offset_s: 0.0               # s skipped from the bag's start
    topics: [""]                      # empty entries ignored; no entry: every topic of the bag
    remap: [""]                       # "/from:=/to"
    clock_publish_frequency_hz: 0.0   # publish /clock with bag time at this rate (0: off)
    delay_s: 0.0                      # s to wait before the first message
    wait_for_subscribers_s: 0.0       # s to wait at most until every topic has a subscriber
    publisher_depth: 10               # history of volatile topics; latched topics keep 1
    exit_when_done: true              # false: stay up (latched topics stay available)
