"""grid_map node: loads a rebar grid file and publishes it latched, with display markers.

Publishes ``/rebar_grid`` (rebar_msgs_py/RebarGrid, reliable + transient_local) and
``/rebar_grid/markers`` (visualization_msgs/MarkerArray). Service ``~/load_grid``
(rebar_msgs_py/LoadGrid) loads another file, as does setting the parameter ``grid_file``; a bad
file is rejected with the reason (the set refused) and the previous grid stays published.
"""

from __future__ import annotations

from rclpy.node import Node
from rebar_msgs_py.msg import RebarGrid as RebarGridMsg
from rebar_msgs_py.srv import LoadGrid
from visualization_msgs.msg import MarkerArray

from rebar_planner.core.grid import GridError, RebarGrid, load_grid
from rebar_planner.nodes.conversions import grid_to_msg
from rebar_planner.nodes.markers import grid_markers
from rebar_planner.nodes.parameters import NodeParameters
from rebar_planner.nodes.qos import LATCHED
from rebar_planner.nodes.spin import run_node
from rebar_planner.paths import grid_path


class GridMapNode(Node):
    """Serves the current rebar grid to the rest of the pipeline."""

    def __init__(self) -> None:
        super().__init__("grid_map")
        declared = NodeParameters(self)
        self._marker_height_m = declared.declare_plain(
            "tall_obstacle_height", 0.15, "markers: boxes whose top is higher are drawn as torso-blocking, m",
            low=0.0, live=True, on_change=self._on_marker_height)
        grid_file = declared.declare_plain(
            "grid_file", "case1", "scenario name (case1) or grid file; a set loads and publishes it (a bad file "
            "is refused with the reason, the previous grid stays)", live=True, on_change=self._on_grid_file)
        declared.refuse_unknown_overrides()
        self._grid_pub = self.create_publisher(RebarGridMsg, "rebar_grid", LATCHED)
        self._marker_pub = self.create_publisher(MarkerArray, "rebar_grid/markers", LATCHED)
        self.create_service(LoadGrid, "~/load_grid", self._on_load_grid)
        self.grid: RebarGrid | None = None
        try:
            self._publish(load_grid(grid_path(grid_file)))
        except GridError as exc:
            self.get_logger().error(f"no grid published: {exc}")

    def _publish(self, grid: RebarGrid) -> None:
        self.grid = grid
        stamp = self.get_clock().now().to_msg()
        self._grid_pub.publish(grid_to_msg(grid, stamp))
        self._marker_pub.publish(grid_markers(grid, stamp, self._marker_height_m))
        self.get_logger().info(f"published grid '{grid.name}': {len(grid.bars)} bars, {len(grid.obstacles)} obstacles")

    def _on_grid_file(self, grid_file: str) -> None:
        """``ros2 param set grid_file``: load and publish it, or refuse the set with the reason (ValueError)."""
        self._publish(load_grid(grid_path(grid_file)))  # GridError is a ValueError: the set is refused

    def _on_marker_height(self, height_m: float) -> None:
        """``ros2 param set tall_obstacle_height``: republish the markers with it."""
        self._marker_height_m = float(height_m)
        if self.grid is not None:
            self._publish(self.grid)

    def _on_load_grid(self, request: LoadGrid.Request, response: LoadGrid.Response) -> LoadGrid.Response:
        try:
            grid = load_grid(grid_path(request.path))
        except GridError as exc:
            response.success, response.message = False, str(exc)
            self.get_logger().warning(f"rejected grid file: {exc}")
        else:
            self._publish(grid)
            response.success, response.message = True, f"loaded {grid.name}"
        if self.grid is not None:
            response.name, response.fingerprint = self.grid.name, self.grid.fingerprint()
        return response


def main(args: list[str] | None = None) -> None:
    run_node(GridMapNode, args)


if __name__ == "__main__":
    main()
