"""The execution stack: grid_map (unless grid:=""), the MuJoCo sim in lockstep, the controller, the recorder.

ros2 launch rebar_planner execution.launch.py --show-args lists the arguments; the node list is
rebar_planner/stacks.py's, the one the harness starts.
"""

from rebar_planner.launch_description import stack_description


def generate_launch_description():
    """The execution stack's LaunchDescription."""
    return stack_description("execution")
