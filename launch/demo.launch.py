"""The whole demo: the planning stack, then sim, controller and recorder on its grid (what `rebar demo` starts).

ros2 launch rebar_planner demo.launch.py --show-args lists the arguments; the node list is
rebar_planner/stacks.py's, the one the harness starts.
"""

from rebar_planner.launch_description import stack_description


def generate_launch_description():
    """The demo stack's LaunchDescription."""
    return stack_description("demo")
