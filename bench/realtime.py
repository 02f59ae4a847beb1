"""Benchmark: a written plan executed through the nodes in real time (not lockstep), with missed ticks counted.

The nodes run as ``rebar demo`` starts them (grid_map, sim, controller under the launch-free harness), once in
lockstep (the baseline, in the same run) and once per real-time factor with the sim stepping against wall-clock
deadlines. Per run: how the goal ended, falls, worst landing, base RMS, and the control loop as both sides saw
it: the controller's ticks, periods it skipped, ticks whose computation overran the 2 ms period, the computation
p99 (ExecuteTrajectory result); the sim's late steps, steps without a fresh command and the real-time factor it
reached (its ``/diagnostics``). A missed tick is a period without a timely command: skipped + overrun on the
controller's side, stale-command steps on the sim's. The last printed line is one JSON object.

    .venv/bin/python bench/realtime.py [--quick] [--plans DIR ...] [--rtf 1.0 0.5 ...] [--params PDIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.robustness import PLANS_DIR, Condition, PlanCase, load_plans, write_condition_params
from rebar_planner import execution as ex
from rebar_planner.commands import CommandError, add_params_option, checked_params_dir
from rebar_planner.core.robot import RobotModel
from rebar_planner.harness import Harness

QUICK_PLAN = "case1_seed0"
DEFAULT_FACTORS = (1.0, 0.5)
DIAGNOSTICS_SETTLE_S = 1.5  # wall: the sim publishes /diagnostics once a second
MS = 1e3


class SimDiagnostics:
    """The newest ``simulation`` status the sim published on /diagnostics, as numbers."""

    def __init__(self, harness: Harness) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.values: dict[str, float] = {}
        self.received_at = 0.0
        harness.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 10)

    def _on(self, msg) -> None:
        for status in msg.status:
            if status.name.endswith(": simulation"):
                self.values = {kv.key: _number(kv.value) for kv in status.values}
                self.received_at = time.monotonic()

    def fresh(self, harness: Harness) -> dict[str, float]:
        """The first status received after now (waits up to a few seconds)."""
        asked = time.monotonic()
        harness.spin_until(lambda: self.received_at > asked, 5.0 + DIAGNOSTICS_SETTLE_S, "the sim's /diagnostics")
        return dict(self.values)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


def run_mode(harness: Harness, case: PlanCase, robot: RobotModel, factor: float | None, params_dir: Path,
             diagnostics: SimDiagnostics) -> dict:
    """Start fresh nodes (lockstep when ``factor`` is None), execute the plan once; the run's record."""
    p = ex.ExecutionParameters(lockstep=factor is None)
    for node in reversed(list(harness.processes)):
        harness.stop(node)
    ex.start_execution_nodes(harness, case.grid_file, p, params_dir=params_dir)
    before, before_wall_s = diagnostics.fresh(harness), time.monotonic()
    result = ex.execute_trajectory(harness, case.trajectory, case.grid, robot, p)
    after, after_wall_s = diagnostics.fresh(harness), time.monotonic()
    tracking = result.tracking
    loop = result.loop or {}
    steps_s = max(after.get("steps", 0) - before.get("steps", 0), 0) * after.get("control_period_s", 0.002)
    return {
        "mode": "lockstep" if factor is None else f"real time x{factor:g}", "real_time_factor": factor,
        "code": result.code.name, "success": result.success, "fell": result.fell,
        "worst_landing_m": tracking.max_landing_lateral_error_m if tracking else None,
        "base_rms_m": tracking.base_position_rms_m if tracking else None,
        "ticks": loop.get("ticks"), "skipped_ticks": loop.get("skipped_ticks"),
        "overrun_ticks": loop.get("overrun_ticks"), "missed_ticks": result.missed_ticks,
        "tick_compute_p99_s": loop.get("tick_compute_p99_s"), "qp_failures": loop.get("qp_failures"),
        "sim_late_steps": after.get("late_steps", 0) - before.get("late_steps", 0),
        "sim_stale_command_steps": after.get("stale_command_steps", 0) - before.get("stale_command_steps", 0),
        "sim_stepped_s": steps_s, "wall_time_s": result.wall_time_s,
        "achieved_real_time_factor": steps_s / (after_wall_s - before_wall_s) if after_wall_s > before_wall_s
        else None,
    }


def _mm(value: float | None) -> str:
    return "n/a" if value is None else f"{MS * value:.2f}"


def print_table(runs: list[dict]) -> None:
    """One row per mode; the tick computation p99 also as a ratio of the lockstep baseline's."""
    base = runs[0]["tick_compute_p99_s"]
    print(f"{'mode':<18} {'code':<10} {'fell':<5} {'land mm':>8} {'rms mm':>7} {'ticks':>6} {'skip':>5} "
          f"{'overrun':>7} {'missed':>6} {'p99 ms':>7} {'x lock':>6} {'sim late':>8} {'stale':>6} {'rtf':>5}")
    for r in runs:
        ratio = r["tick_compute_p99_s"] / base if base and r["tick_compute_p99_s"] else float("nan")
        rtf = r["achieved_real_time_factor"]
        print(f"{r['mode']:<18} {r['code']:<10} {r['fell']!s:<5} {_mm(r['worst_landing_m']):>8} "
              f"{_mm(r['base_rms_m']):>7} {r['ticks']!s:>6} {r['skipped_ticks']!s:>5} {r['overrun_ticks']!s:>7} "
              f"{r['missed_ticks']!s:>6} {_mm(r['tick_compute_p99_s']):>7} {ratio:>6.2f} "
              f"{int(r['sim_late_steps']):>8} {int(r['sim_stale_command_steps']):>6} "
              f"{(rtf if rtf is not None else float('nan')):>5.2f}")


def main() -> None:
    """Run lockstep then each real-time factor on each plan; print the table and the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"plan {QUICK_PLAN} only")
    parser.add_argument("--plans", type=Path, nargs="+", default=None,
                        help=f"plan directories (default: {QUICK_PLAN} from test/data/plans)")
    parser.add_argument("--rtf", type=float, nargs="+", default=list(DEFAULT_FACTORS),
                        help="real-time factors of the sim (default 1.0 0.5)")
    add_params_option(parser)
    parser.add_argument("--out", type=Path, default=Path("out/realtime"), help="node logs (default out/realtime)")
    args = parser.parse_args()
    try:
        params_dir = checked_params_dir(args.params_dir)
    except CommandError as exc:
        raise SystemExit(str(exc)) from None
    cases = load_plans(args.plans or [PLANS_DIR / QUICK_PLAN], None)
    robot = RobotModel.from_yaml()
    runs: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="rebar_realtime_") as tmp, \
            Harness(log_dir=args.out / "logs", env={"PYTHONPATH": str(ex.package_source_root())}) as harness:
        diagnostics = SimDiagnostics(harness)
        for case in cases:
            for factor in [None, *args.rtf]:
                overrides = {} if factor is None else {"sim": {"real_time_factor": factor}}
                run_dir = write_condition_params(params_dir, Condition(f"rtf {factor}", overrides),
                                                 Path(tmp) / f"{case.name}_{factor}")
                record = run_mode(harness, case, robot, factor, run_dir, diagnostics)
                record["plan"] = case.name
                runs.append(record)
                print(f"{case.name}: {record['mode']}: {record['code']}, missed {record['missed_ticks']}, "
                      f"stale-command steps {record['sim_stale_command_steps']:.0f}", flush=True)
    print(f"\nprofile: {params_dir.name if params_dir else 'default (config/params)'}; plans "
          f"{', '.join(c.name for c in cases)}")
    print_table(runs)
    real_time = [r for r in runs if r["real_time_factor"] is not None]
    at_one = [r for r in real_time if r["real_time_factor"] == 1.0]
    print(json.dumps({
        "runs": runs,
        "real_time_x1_missed_ticks": sum(r["missed_ticks"] or 0 for r in at_one) if at_one else None,
        "real_time_x1_stale_command_steps": sum(r["sim_stale_command_steps"] for r in at_one) if at_one else None,
        "real_time_success_fraction": (sum(r["success"] for r in real_time) / len(real_time)) if real_time else None,
    }))


if __name__ == "__main__":
    main()
