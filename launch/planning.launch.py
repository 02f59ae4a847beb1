"""The planning stack: grid_map, torso_planner, `servers` to_servers and the contact_planner.

ros2 launch rebar_planner planning.launch.py --show-args lists the arguments; the node list is
rebar_planner/stacks.py's, the one the harness starts.
"""

from rebar_planner.launch_description import stack_description


def generate_launch_description():
    """The planning stack's LaunchDescription."""
    return stack_description("planning")
