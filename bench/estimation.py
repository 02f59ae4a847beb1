"""Benchmark: state estimation with and without motion capture over whole case1 plans (issue #14).

Each plan (test/data/plans) runs in process (lockstep sim + controller, test/support/lockstep_plan.py) on the
realistic profile (config/profiles/realistic: rolling ball feet, datasheet sensor noise, 3 ms latency), twice:

- ``mocap``: the controller on the motion-capture complementary filter (core/control/estimator.py), the
  profile's own; a kinematic-inertial filter (core/control/ekf.py) rides along on the same readings, unused,
  so its drift is measured on the same walk (``observer``);
- ``ekf``: the controller on the kinematic-inertial filter, no motion capture after the start pose.

Per run: the estimated base position against the simulator's truth over the walk (median, p99, the final
drift and its axes), the yaw error (final, largest), whether the robot fell (the fall detector's safe stop, or
the base 3 cm below the plan's lowest), the worst landing's distance from its bar axis, the base position RMS
against the plan, and the estimator's update time (median, p99; the controller's whole tick beside it, for
the 2 ms budget). Last, both estimators are timed on the first EKF run's recorded readings, interleaved reading
by reading, outside the loop (a loaded machine slows both alike). The closed loop is not bitwise repeatable
from run to run (sub-mm differences grow over a plan), so single figures move between runs. Prints a table;
the last line is one JSON object.

    .venv/bin/python bench/estimation.py [--quick] [--plans NAME ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rebar_planner.core.control.controller import ControllerParameters, LocomotionController
from rebar_planner.core.control.ekf import KinematicInertialEstimator
from rebar_planner.core.control.estimator import StateEstimator
from rebar_planner.core.grid import load_grid
from rebar_planner.core.plan_check import read_plan
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim import RebarSim
from rebar_planner.paths import config_path
from test.support.lockstep_plan import Profile, run_plan_in_process

ROOT = Path(__file__).resolve().parents[1]
PLANS_DIR = ROOT / "test" / "data" / "plans"
PLANS = ("case1_seed0", "case1_seed0_roll5mm", "case1_seed3_roll5mm")
QUICK_PLANS = ("case1_seed0_roll5mm",)
QUICK_RUN_S = 4.0  # --quick: the first seconds of the plan (hold included)
HOLD_S = 0.5
SETTLE_S = 0.3
SAG_M = 0.03  # fell: the base this far below the plan's lowest base height
DRIFT_GOAL_M = 0.03  # issue #14: the EKF's final drift below this
TICK_BUDGET_S = 0.002
MM = 1e3


class Observer:
    """Per tick: the controller's estimate against the truth, timings, and an optional ride-along EKF."""

    def __init__(self, robot: RobotModel, ride_along: KinematicInertialEstimator | None) -> None:
        self.robot = robot
        self.ride_along = ride_along
        self.errors: list[np.ndarray] = []  # controller's estimate - truth, m
        self.yaw_errors: list[float] = []
        self.ride_errors: list[np.ndarray] = []
        self.update_s: list[float] = []  # the controller's estimator update
        self.inputs: list[tuple] = []  # (reading, stance) of each update, for the isolated timing
        self.tick_s: list[float] = []  # the controller's update_state + tick
        self._wrapped = False
        self._tick_start_s = 0.0

    def attach(self, controller: LocomotionController) -> None:
        """Time the controller's estimator and tick; feed the ride-along EKF the same readings."""
        estimator, update_state, tick = controller.estimator, controller.update_state, controller.tick
        update = estimator.update

        def timed_update(reading, stance):
            t0 = time.perf_counter()
            out = update(reading, stance)
            self.update_s.append(time.perf_counter() - t0)
            self.inputs.append((reading, np.array(stance, dtype=bool)))
            if self.ride_along is not None:
                self.ride_along.update(reading, stance)
            return out

        def timed_state(reading, now_s=None):
            self._tick_start_s = time.perf_counter()
            update_state(reading, now_s)

        def timed_tick(now_s):
            out = tick(now_s)
            self.tick_s.append(time.perf_counter() - self._tick_start_s)
            return out

        estimator.update = timed_update
        controller.update_state, controller.tick = timed_state, timed_tick
        self._wrapped = True

    def __call__(self, sim: RebarSim, controller: LocomotionController, now_s: float, result) -> None:
        if not self._wrapped:  # the first tick's state is already in: time (and ride along) from the next one
            self.attach(controller)
        q, _ = sim.configuration()
        truth = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().matrix()
        self.errors.append(controller.estimator.position - q[0:3])
        self.yaw_errors.append(float(pin.log3(controller.estimator.rotation @ truth.T)[2]))
        if self.ride_along is not None and self.ride_along.time_s is not None:
            self.ride_errors.append(self.ride_along.position - q[0:3])


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples)
    return {"median_s": float(np.median(a)), "p99_s": float(np.percentile(a, 99))} if a.size else {}


def _errors(errors: list[np.ndarray]) -> dict:
    e = np.asarray(errors)
    n = np.linalg.norm(e, axis=1)
    return {"median_m": float(np.median(n)), "p99_m": float(np.percentile(n, 99)), "max_m": float(n.max()),
            "final_m": float(n[-1]), "final_xyz_m": [float(x) for x in e[-1]],
            "max_abs_xyz_m": [float(x) for x in np.abs(e).max(axis=0)]}


def run(robot: RobotModel, grid, name: str, mocap: bool, run_s: float | None) -> tuple[dict, list[tuple]]:
    """One plan with the motion-capture filter (a ride-along EKF beside it) or with the EKF in control; returns
    the figures and the estimator's inputs."""
    plan = read_plan(PLANS_DIR / name).trajectory
    profile = Profile.from_dir(config_path("profiles", "realistic"))
    estimator = dataclasses.replace(profile.estimator, use_motion_capture=mocap)
    profile = dataclasses.replace(profile, estimator=estimator)
    ride_along = KinematicInertialEstimator(robot, dataclasses.replace(estimator, use_motion_capture=False)) \
        if mocap else None
    observer = Observer(robot, ride_along)
    t0 = time.perf_counter()
    # Slip detection off: realistic stance feet slide off their bars, and the safe stance would end the plan
    # (test_execute_real_plan.py); this bench measures the estimate over whole plans.
    record, _, report = run_plan_in_process(robot, grid, plan, HOLD_S, run_s=run_s, settle_s=SETTLE_S,
                                            profile=profile, on_tick=observer,
                                            params=ControllerParameters(slip_distance_m=math.inf))
    wall_s = time.perf_counter() - t0
    stopped = "safe_stop" in set(record["mode"])
    sagged = bool(record["base_position"][:, 2].min() < plan.base_pose[:, 2].min() - SAG_M)
    out = {
        "plan": name, "estimator": "mocap" if mocap else "ekf", "sim_s": float(record["time_s"][-1]),
        "wall_s": wall_s, "fell": stopped or sagged, "safe_stop": stopped, "sagged": sagged,
        "landings": len(report.landings), "planned_landings": len(plan.segment_starts),
        "worst_landing_m": report.max_landing_lateral_error_m, "base_rms_m": report.base_position_rms_m,
        "position_error": _errors(observer.errors),
        "yaw_final_rad": abs(observer.yaw_errors[-1]), "yaw_max_rad": float(np.max(np.abs(observer.yaw_errors))),
        "update": _stats(observer.update_s), "tick": _stats(observer.tick_s),
    }
    if ride_along is not None:
        out["observer_error"] = _errors(observer.ride_errors)
    return out, observer.inputs


def isolated_timing(robot: RobotModel, inputs: list[tuple], params) -> dict[str, dict[str, float]]:
    """Both estimators' update times on the same recorded readings, interleaved reading by reading (outside the
    loop: no sim, no WBC; a loaded machine slows both alike)."""
    estimators = {"mocap": StateEstimator(robot, dataclasses.replace(params, use_motion_capture=True)),
                  "ekf": KinematicInertialEstimator(robot, dataclasses.replace(params, use_motion_capture=False))}
    times: dict[str, list[float]] = {name: [] for name in estimators}
    for reading, stance in inputs:
        for name, estimator in estimators.items():
            t0 = time.perf_counter()
            estimator.update(reading, stance)
            times[name].append(time.perf_counter() - t0)
    return {name: _stats(samples[1:]) for name, samples in times.items()}


def _row(label: str, r: dict, e: dict) -> str:
    xyz = "/".join(f"{MM * x:+.1f}" for x in e["final_xyz_m"])
    landings = f"{r['landings']}/{r['planned_landings']}"
    return (f"{r['plan']:<22}{label:<10}{MM * e['median_m']:>7.1f}{MM * e['p99_m']:>7.1f}{MM * e['final_m']:>7.1f}"
            f"  {xyz:<20}{np.degrees(r['yaw_final_rad']):>6.2f}{r['fell']!s:>6}{landings:>7}"
            f"{MM * r['worst_landing_m']:>7.1f}{MM * r['base_rms_m']:>7.1f}"
            f"{MM * r['update'].get('median_s', np.nan):>8.3f}{MM * r['update'].get('p99_s', np.nan):>7.3f}"
            f"{MM * r['tick'].get('p99_s', np.nan):>8.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"one plan, its first {QUICK_RUN_S:.0f} s")
    parser.add_argument("--plans", nargs="+", default=None, help=f"plan names in test/data/plans (default {PLANS})")
    args = parser.parse_args()
    plans = args.plans or (QUICK_PLANS if args.quick else PLANS)
    run_s = QUICK_RUN_S if args.quick else None
    robot = RobotModel.from_yaml()
    grid = load_grid(config_path("grids", "case1.yaml"))
    results, inputs = [], []
    for name in plans:
        for mocap in (True, False):
            result, recorded = run(robot, grid, name, mocap, run_s)
            results.append(result)
            inputs = recorded if not mocap and not inputs else inputs  # the first EKF run's readings
    isolated = isolated_timing(robot, inputs, Profile.from_dir(config_path("profiles", "realistic")).estimator)

    print(f"estimation benchmark: realistic profile, {'quick' if args.quick else 'whole plans'}; errors in mm "
          f"(estimate - truth), yaw in deg, times in ms")
    print(f"{'plan':<22}{'estimator':<10}{'median':>7}{'p99':>7}{'final':>7}  {'final x/y/z':<20}{'yaw':>6}"
          f"{'fell':>6}{'land':>7}{'worst':>7}{'rms':>7}{'upd med':>8}{'p99':>7}{'tick99':>8}")
    for r in results:
        print(_row(r["estimator"], r, r["position_error"]))
        if "observer_error" in r:
            print(_row("(ekf obs)", {**r, "update": {}, "tick": {}}, r["observer_error"]))
    print(f"update time on {len(inputs)} recorded readings, interleaved (ms): "
          + ", ".join(f"{name} median {MM * t['median_s']:.3f} p99 {MM * t['p99_s']:.3f}"
                      for name, t in isolated.items()))
    ekf = [r for r in results if r["estimator"] == "ekf"]
    mocap = [r for r in results if r["estimator"] == "mocap"]
    summary = {
        "bench": "estimation", "quick": bool(args.quick), "plans": list(plans),
        "ekf_final_drift_m": max(r["position_error"]["final_m"] for r in ekf),
        "ekf_p99_error_m": max(r["position_error"]["p99_m"] for r in ekf),
        "ekf_median_error_m": max(r["position_error"]["median_m"] for r in ekf),
        "ekf_yaw_final_rad": max(r["yaw_final_rad"] for r in ekf),
        "ekf_fell": any(r["fell"] for r in ekf),
        "ekf_worst_landing_m": max(r["worst_landing_m"] for r in ekf),
        "ekf_landings_missing": sum(r["planned_landings"] - r["landings"] for r in ekf),
        "ekf_base_rms_m": max(r["base_rms_m"] for r in ekf),
        "ekf_observer_final_drift_m": max(r["observer_error"]["final_m"] for r in mocap),
        "ekf_observer_p99_error_m": max(r["observer_error"]["p99_m"] for r in mocap),
        "mocap_final_error_m": max(r["position_error"]["final_m"] for r in mocap),
        "mocap_p99_error_m": max(r["position_error"]["p99_m"] for r in mocap),
        "mocap_fell": any(r["fell"] for r in mocap),
        "mocap_worst_landing_m": max(r["worst_landing_m"] for r in mocap),
        "mocap_base_rms_m": max(r["base_rms_m"] for r in mocap),
        "ekf_update_median_s": float(np.median([r["update"]["median_s"] for r in ekf])),
        "ekf_update_p99_s": max(r["update"]["p99_s"] for r in ekf),
        "mocap_update_median_s": float(np.median([r["update"]["median_s"] for r in mocap])),
        "ekf_tick_median_s": float(np.median([r["tick"]["median_s"] for r in ekf])),
        "ekf_tick_p99_s": max(r["tick"]["p99_s"] for r in ekf),
        "mocap_tick_median_s": float(np.median([r["tick"]["median_s"] for r in mocap])),
        "ekf_update_isolated_median_s": isolated["ekf"]["median_s"],
        "ekf_update_isolated_p99_s": isolated["ekf"]["p99_s"],
        "mocap_update_isolated_median_s": isolated["mocap"]["median_s"],
        "mocap_update_isolated_p99_s": isolated["mocap"]["p99_s"],
        "tick_budget_s": TICK_BUDGET_S, "drift_goal_m": DRIFT_GOAL_M,
        "runs": results,
    }
    summary["ekf_drift_goal_met"] = summary["ekf_final_drift_m"] < DRIFT_GOAL_M and not summary["ekf_fell"]
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
