"""`rebar bag info|plot|render|reindex BAG`: what a recorded run holds, figures and an animation from it,
repair after a crash."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rebar_planner.commands import CommandError

# Topics the figures look for; all optional, so that any bag with some of them works.
TOPICS = {
    "odom": "/odom",
    "joint_states": "/joint_states",
    "reference": "/whole_body_trajectory",
    "torso_path": "/torso_path",
    "grid": "/rebar_grid",
}


def register(subparsers) -> None:
    parser = subparsers.add_parser("bag", help="inspect, plot or reindex a recorded rosbag2 (MCAP) run")
    actions = parser.add_subparsers(dest="bag_command", required=True, metavar="ACTION")
    info = actions.add_parser("info", help="topics, types, message counts, duration")
    info.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or one .mcap file)")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)
    plot = actions.add_parser("plot", help="figures: base top view, joint states, tracking (where the topics exist)")
    plot.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or one .mcap file)")
    plot.add_argument("--out", required=True, type=Path, metavar="DIR", help="where PNGs and plots.json go")
    for key, default in TOPICS.items():
        plot.add_argument(f"--{key.replace('_', '-')}-topic", default=default, dest=f"{key}_topic",
                          help=f"topic for {key.replace('_', ' ')} (default {default})")
    plot.set_defaults(func=run_plot)
    render = actions.add_parser("render", help="an animated GIF of the run: the recorded states replayed in MuJoCo")
    render.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or one .mcap file)")
    render.add_argument("--grid", required=True, metavar="GRID", help="the run's grid: case1..3 or a grid file")
    render.add_argument("--out", required=True, type=Path, metavar="FILE", help="the GIF to write")
    render.add_argument("--robot", default=None, metavar="FILE", help="robot file (default config/robot/go1.yaml)")
    render.add_argument("--fps", type=float, default=None, help="frames per second of run time (default 10)")
    render.set_defaults(func=run_render)
    reindex = actions.add_parser("reindex", help="rewrite metadata.yaml from the MCAP files (after a crash)")
    reindex.add_argument("bag", type=Path, metavar="BAG", help="bag directory")
    reindex.set_defaults(func=run_reindex)


def _open(path: Path):
    from rebar_planner.bag import BagError, BagReader

    try:
        return BagReader(path)
    except BagError as exc:
        raise CommandError(str(exc)) from None


def run_info(args: argparse.Namespace) -> int:
    summary = _open(args.bag).summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    state = "complete" if summary["complete"] else "unfinished (recorder did not close it)"
    if not summary["has_metadata_file"]:
        state += "; no metadata.yaml, described from the MCAP files"
    elif summary["metadata_was_stale"]:
        state += "; metadata.yaml is stale, described from the MCAP files (rebar bag reindex fixes it)"
    print(f"Bag:          {summary['path']} ({state})")
    print(f"Storage:      {summary['storage_identifier']}, ros_distro {summary['ros_distro'] or '?'}")
    print(f"Files:        {', '.join(f['path'] for f in summary['files'])}")
    print(f"Duration:     {summary['duration_s']:.3f} s")
    if summary["starting_time_ns"] is not None:
        sec, nsec = divmod(summary["starting_time_ns"], 1_000_000_000)
        print(f"Start:        {sec}.{nsec:09d} s since epoch")
    print(f"Messages:     {summary['message_count']}")
    width = max((len(t["name"]) for t in summary["topics"]), default=5)
    print("Topics:")
    for t in summary["topics"]:
        latched = "  latched" if t["latched"] else ""
        print(f"  {t['name']:<{width}}  {t['type']:<40} {t['message_count']:>8}{latched}")
    return 0


def run_reindex(args: argparse.Namespace) -> int:
    from rebar_planner.bag import BagError
    from rebar_planner.bag.reader import reindex

    try:
        metadata = reindex(args.bag)
    except BagError as exc:
        raise CommandError(str(exc)) from None
    print(f"{args.bag}: metadata.yaml lists {metadata.message_count} messages in {len(metadata.files)} file(s)")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from rebar_planner.bag import BagError
    from rebar_planner.bag import series as s
    from rebar_planner.bag.plots import plot_joint_states, plot_top_view, plot_tracking

    reader = _open(args.bag)
    topics = reader.topics
    have = {key: getattr(args, f"{key}_topic") for key in TOPICS if getattr(args, f"{key}_topic") in topics}
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict = {"bag": str(args.bag), "figures": {}, "topics_used": have}
    try:
        odom = s.odometry(reader, have["odom"]) if "odom" in have else None
        reference = s.reference_trajectory(reader, have["reference"]) if "reference" in have else None
        torso = s.path_xy(reader, have["torso_path"]) if "torso_path" in have else None
        grid = s.grid_geometry(reader, have["grid"]) if "grid" in have else None
        if any(x is not None for x in (odom, reference, torso, grid)):
            report["figures"]["top_view"] = str(plot_top_view(args.out / "base_top_view.png", odom, reference, torso,
                                                              grid))
        if "joint_states" in have:
            joints = s.joint_states(reader, have["joint_states"])
            report["figures"]["joint_states"] = str(plot_joint_states(args.out / "joint_states.png", joints))
            report["joint_states"] = {"samples": int(joints.time_s.size), "joints": joints.names}
        if odom is not None and reference is not None:
            error = s.tracking(odom, reference)
            report["figures"]["tracking"] = str(plot_tracking(args.out / "tracking.png", error))
            report["tracking"] = {"samples": int(error.time_s.size), "rms_position_error_m": error.rms_m,
                                  "max_position_error_m": float(error.error_m.max()) if error.error_m.size else None}
    except BagError as exc:
        raise CommandError(str(exc)) from None
    if not report["figures"]:
        raise CommandError(f"{args.bag}: none of the topics {sorted(set(TOPICS.values()))} is in the bag "
                           f"(it has {sorted(topics)})")
    (args.out / "plots.json").write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
    for name, path in report["figures"].items():
        print(f"{name}: {path}")
    return 0


def run_render(args: argparse.Namespace) -> int:
    """Replay the bag's /odom and /joint_states in the MuJoCo world of ``--grid`` and write a GIF."""
    from rebar_planner.core.grid import GridError, load_grid
    from rebar_planner.paths import grid_path

    try:
        grid = load_grid(grid_path(args.grid))
    except (GridError, OSError) as exc:
        raise CommandError(f"--grid: {exc}") from None
    path = render_bag(_open(args.bag), grid, args.out, args.robot, args.fps)
    print(f"wrote {path}")
    return 0


def render_bag(reader, grid, out: Path, robot_file: str | None = None, fps: float | None = None) -> Path:
    """The animation of a bag's run (CommandError naming what is missing or why rendering failed)."""
    from rebar_planner.bag import BagError
    from rebar_planner.bag import series as s
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.sim.video import RecordedRun, VideoParameters, render_run, save_animation

    counts = {t["name"]: t["message_count"] for t in reader.summary()["topics"]}
    missing = [t for t in (TOPICS["odom"], TOPICS["joint_states"]) if not counts.get(t)]
    if missing:
        raise CommandError(f"the bag has no messages on {', '.join(missing)}: nothing to render")
    try:
        pose, joints = s.odometry(reader, TOPICS["odom"]), s.joint_states(reader, TOPICS["joint_states"])
    except BagError as exc:
        raise CommandError(str(exc)) from None
    params = VideoParameters(**({"fps": fps} if fps else {}))
    run = RecordedRun(pose.time_s, pose.xyz, pose.quat_xyzw, joints.time_s, joints.names, joints.position)
    try:
        frames = render_run(RobotModel.from_yaml(robot_file), grid, run, params)
    except Exception as exc:  # mujoco.FatalError (no OpenGL), ValueError (series that do not overlap)
        raise CommandError(f"cannot render: {exc} (headless: MUJOCO_GL=egl, set before mujoco is imported)") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    return save_animation(frames, out, params.fps)
