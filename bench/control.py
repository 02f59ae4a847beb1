"""Benchmark: MPC solve time, WBC tick time and the real-time factor of sim + controller (case1 crawl).

Warm-up first, then a lockstep run of the hand-built crawl on case1 with every MPC solve and
WBC tick timed. Baselines measured in the same run: cold-started MPC and WBC (a fresh QP per
call, on states recorded in the run) and the simulator alone (joint PD, no controller).
Targets on the 2-core machine: MPC p99 < 5 ms, WBC p99 < 1 ms, real-time factor >= 1.
The last printed line is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rebar_planner.core.control.controller import LocomotionController
from rebar_planner.core.control.loop import run_lockstep
from rebar_planner.core.control.mpc import CentroidalMpc
from rebar_planner.core.control.reference import Reference, crawl_reference, two_bar_crawl_footholds
from rebar_planner.core.control.wbc import WholeBodyController
from rebar_planner.core.grid import load_grid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim import JointCommand, RebarSim

ROOT = Path(__file__).resolve().parents[1]


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples)
    return {"median_s": float(np.median(a)), "p99_s": float(np.percentile(a, 99)), "n": int(a.size)}


def _timed(fn, sink: list[float], args_sink: list | None = None):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        sink.append(time.perf_counter() - t0)
        if args_sink is not None:
            args_sink.append((args, kwargs))
        return out
    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short run (2 s of sim time, fewer baselines)")
    args = parser.parse_args()
    robot = RobotModel.from_yaml()
    grid = load_grid(ROOT / "config" / "grids" / "case1.yaml")
    start, landings = two_bar_crawl_footholds(7, 5, 0.1125, 0.2625, 0.075)
    trajectory = crawl_reference(robot, grid, start, landings, stand_up=False)
    reference = Reference(trajectory, robot)
    duration = 2.0 if args.quick else reference.duration_s

    sim = RebarSim(robot, grid)
    sim.reset(np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]]))
    controller = LocomotionController(robot)
    controller.update_state(sim.read_sensors())
    controller.execute(reference, 0.0)
    run_lockstep(sim, controller, 0.3)  # warm-up: first QP set-ups, caches

    mpc_times: list[float] = []
    wbc_times: list[float] = []
    mpc_calls: list = []
    wbc_calls: list = []
    controller.mpc.solve = _timed(controller.mpc.solve, mpc_times, mpc_calls)
    controller.wbc.solve = _timed(controller.wbc.solve, wbc_times, wbc_calls)
    t0 = time.perf_counter()
    run_lockstep(sim, controller, duration, keep_record=False)
    loop_wall = time.perf_counter() - t0
    rtf = duration / loop_wall

    # Baselines in the same run: cold QPs on recorded calls, and the simulator alone.
    n_cold = 20 if args.quick else 60
    mpc_cold, wbc_cold = [], []
    for i in np.linspace(0, len(mpc_calls) - 1, min(n_cold, len(mpc_calls))).astype(int):
        (state, ref, t_ref), _ = mpc_calls[i]
        fresh = CentroidalMpc(robot.mass_kg, controller.mpc.inertia_body, controller.mpc.p)
        t1 = time.perf_counter()
        fresh.solve(state, ref, t_ref)
        mpc_cold.append(time.perf_counter() - t1)
    for i in np.linspace(0, len(wbc_calls) - 1, min(n_cold, len(wbc_calls))).astype(int):
        call_args, call_kwargs = wbc_calls[i]
        fresh = WholeBodyController(robot, controller.wbc.p)
        t1 = time.perf_counter()
        fresh.solve(*call_args, **call_kwargs)
        wbc_cold.append(time.perf_counter() - t1)
    alone = RebarSim(robot, grid)
    alone.reset(np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]]))
    nj = robot.nj
    alone.set_command(JointCommand(trajectory.joint_positions[0].copy(), np.zeros(nj), np.zeros(nj),
                                   np.full(nj, 80.0), np.full(nj, 2.0)))
    t1 = time.perf_counter()
    alone.advance(duration)
    sim_rtf = duration / (time.perf_counter() - t1)

    mpc, wbc = _stats(mpc_times), _stats(wbc_times)
    mpc_c, wbc_c = _stats(mpc_cold), _stats(wbc_cold)
    rows = [
        ("MPC solve (warm)", mpc, mpc_c, 5e-3),
        ("WBC tick (model + QP)", wbc, wbc_c, 1e-3),
    ]
    print(f"control benchmark: case1 crawl, {duration:.1f} s of sim time in lockstep "
          f"({'quick' if args.quick else 'full'})")
    print(f"{'figure':<24}{'median ms':>11}{'p99 ms':>9}{'n':>7}{'cold median ms':>16}{'warm/cold':>11}"
          f"{'target ms':>11}")
    for name, s, cold, target in rows:
        print(f"{name:<24}{1e3 * s['median_s']:>11.3f}{1e3 * s['p99_s']:>9.3f}{s['n']:>7}"
              f"{1e3 * cold['median_s']:>16.3f}{s['median_s'] / cold['median_s']:>11.2f}{1e3 * target:>11.1f}")
    print(f"{'real-time factor':<24}{rtf:>11.3f}   (sim alone {sim_rtf:.1f}: controller share "
          f"{1.0 - rtf / sim_rtf:.0%} of the loop; target >= 1)")
    print(json.dumps({
        "bench": "control", "median_s": wbc["median_s"], "p99_s": wbc["p99_s"],
        "wbc_median_s": wbc["median_s"], "wbc_p99_s": wbc["p99_s"], "wbc_cold_median_s": wbc_c["median_s"],
        "mpc_median_s": mpc["median_s"], "mpc_p99_s": mpc["p99_s"], "mpc_cold_median_s": mpc_c["median_s"],
        "mpc_warm_over_cold": mpc["median_s"] / mpc_c["median_s"],
        "wbc_warm_over_cold": wbc["median_s"] / wbc_c["median_s"],
        "real_time_factor": rtf, "sim_alone_real_time_factor": sim_rtf, "sim_time_s": duration,
        "quick": bool(args.quick)}))


if __name__ == "__main__":
    main()
