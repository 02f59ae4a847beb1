# grid_map node (rebar_planner/nodes/grid_map.py): both parameters are live (ros2 param set).
/**:
  ros__parameters:
    grid_file: case1              # scenario name (case1..case3) or grid file; a set loads and publishes it
    tall_obstacle_height: 0.15    # m, markers: boxes whose top is higher are drawn as torso-blocking
