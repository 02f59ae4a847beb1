"""`rebar reachability --out DIR`: fit the feet's superquadrics and draw the paper's Fig. 3."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rebar_planner.commands import CommandError

LEG_COLORS = {"FL": "tab:red", "FR": "tab:blue", "RL": "tab:orange", "RR": "tab:green"}


def register(subparsers) -> None:
    parser = subparsers.add_parser("reachability", help="fit the feet's reachability superquadrics (paper Fig. 3)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--robot", type=Path, default=None, help="robot YAML file (default config/robot/go1.yaml)")
    parser.add_argument("--params", type=Path, default=None,
                        help="search parameters (default config/params/contact_planner.yaml)")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="reachability cache to refresh (default ~/.cache/rebar_planner)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from rebar_planner.core.reachability import DEFAULT_CACHE_DIR, cache_file, fit_reachability, write_cache
    from rebar_planner.core.robot import RobotModel
    from rebar_planner.core.search import load_search_parameters

    try:
        robot = RobotModel.from_yaml(args.robot)
        params = load_search_parameters(args.params).reachability
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"cannot create output directory {args.out}: {exc.strerror}") from None
    with tqdm(total=len(robot.legs), desc="fitting superquadrics", unit="leg") as bar:
        try:
            model = fit_reachability(robot, params, on_leg_done=lambda leg: bar.update(1))
        except ValueError as exc:
            raise CommandError(str(exc)) from None
    write_cache(model, cache_file(robot, params, args.cache_dir or DEFAULT_CACHE_DIR))
    summary = {
        "robot": robot.config.name,
        "key": model.key,
        "epsilon_m": params.epsilon_m,
        "coverage": params.coverage,
        "legs": {},
    }
    for leg in robot.legs:
        region, samples = model.regions[leg], model.samples[leg]
        inliers = samples.foot_xyz[~samples.outlier, :2]
        summary["legs"][leg] = {
            "x0": region.x0, "y0": region.y0, "A": region.A, "B": region.B, "a": region.a, "b": region.b,
            "area_m2": region.area_m2,
            "ground_samples": len(samples.foot_xyz),
            "outliers": int(np.count_nonzero(samples.outlier)),
            "enclosed_fraction": float(region.contains(inliers).mean()),
        }
    (args.out / "reachability.json").write_text(json.dumps(summary, indent=2))
    draw_figure(model, robot, params.epsilon_m, args.out / "reachability.png")
    print(json.dumps({"out": str(args.out), "legs": {k: round(v["area_m2"], 4) for k, v in summary["legs"].items()}}))
    return 0


def draw_figure(model, robot, epsilon_m: float, path: Path) -> None:
    """Samples in contact (dots), outliers (crosses) and the fitted superquadrics, base frame, top view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 6.0))
    for i, leg in enumerate(robot.legs):
        color = LEG_COLORS.get(leg, f"C{i}")
        samples = model.samples[leg]
        kept, dropped = samples.foot_xyz[~samples.outlier], samples.foot_xyz[samples.outlier]
        ax.scatter(kept[:, 0], kept[:, 1], s=4, color=color, alpha=0.6, label=f"{leg} samples")
        ax.scatter(dropped[:, 0], dropped[:, 1], s=8, marker="x", color="gray", alpha=0.5,
                   label="outliers" if i == 0 else None)
        boundary = model.regions[leg].boundary()
        ax.plot(boundary[:, 0], boundary[:, 1], color=color, lw=2)
        hip = robot.nominal_hip_offsets[i]
        ax.plot(hip[0], hip[1], "k+", ms=10)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x in base frame (m)")
    ax.set_ylabel("y in base frame (m)")
    ax.set_title(f"{robot.config.name}: reachability superquadrics, samples within "
                 f"{1000 * epsilon_m:.0f} mm of the ground")
    ax.legend(loc="upper right", fontsize=7, markerscale=2)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)

