"""Benchmark: MPC solve time, WBC tick time per hierarchy and the real-time factor of sim + controller (case1 crawl).

Per WBC hierarchy (WbcParameters.hierarchy: "strict", the default, then "weighted"): warm-up first, then
a lockstep run of the hand-built crawl on case1 with every MPC solve and WBC tick timed. Then both
hierarchies replay the default run's recorded WBC calls, interleaved call by call (each warm-started
through the sequence): the paired ratio on identical states. Baselines measured in the same run:
cold-started MPC and WBC (a fresh QP per call, on states recorded in the run) and the simulator alone
(joint PD, no controller). Targets on the 2-core machine: MPC p99 < 5 ms, WBC p99 < 1 ms, real-time
factor >= 1. The last printed line is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from rebar_planner.core.control.controller import ControllerParameters, LocomotionController
from rebar_planner.core.control.loop import run_lockstep
from rebar_planner.core.control.mpc import CentroidalMpc
from rebar_planner.core.control.reference import Reference, crawl_reference, two_bar_crawl_footholds
from rebar_planner.core.control.wbc import HIERARCHIES, WbcParameters, WholeBodyController
from rebar_planner.core.grid import load_grid
from rebar_planner.core.robot import RobotModel
from rebar_planner.core.sim import JointCommand, RebarSim

ROOT = Path(__file__).resolve().parents[1]


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples)
    return {"median_s": float(np.median(a)), "p99_s": float(np.percentile(a, 99)), "n": int(a.size)}


def _timed(fn, sink: list[float], args_sink: list | None = None, result_sink: list | None = None):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        sink.append(time.perf_counter() - t0)
        if args_sink is not None:
            args_sink.append((args, kwargs))
        if result_sink is not None:
            result_sink.append(out)
        return out
    return wrapper


@dataclasses.dataclass
class _Run:
    """One timed lockstep run of one WBC hierarchy."""

    hierarchy: str
    mpc_times: list[float]
    wbc_times: list[float]
    mpc_calls: list
    wbc_calls: list
    wbc_results: list
    controller: LocomotionController
    real_time_factor: float

    @property
    def qp_tick_fraction(self) -> float:
        """Share of the WBC ticks that needed a proxsuite QP (strict: the others were closed form)."""
        return float(np.mean([bool(r.qp_levels) for r in self.wbc_results]))


def _lockstep_run(robot, grid, trajectory, reference, duration: float, hierarchy: str) -> _Run:
    """Warm-up, then ``duration`` s of the crawl in lockstep with every MPC solve and WBC tick timed."""
    params = ControllerParameters()
    sim = RebarSim(robot, grid)
    sim.reset(np.concatenate([trajectory.base_pose[0], trajectory.joint_positions[0]]))
    controller = LocomotionController(robot, params, wbc_params=WbcParameters(
        control_period_s=params.wbc_period_s, hierarchy=hierarchy))
    controller.update_state(sim.read_sensors())
    controller.execute(reference, 0.0)
    run_lockstep(sim, controller, 0.3)  # warm-up: first QP set-ups, caches
    run = _Run(hierarchy, [], [], [], [], [], controller, 0.0)
    controller.mpc.solve = _timed(controller.mpc.solve, run.mpc_times, run.mpc_calls)
    controller.wbc.solve = _timed(controller.wbc.solve, run.wbc_times, run.wbc_calls, run.wbc_results)
    t0 = time.perf_counter()
    run_lockstep(sim, controller, duration, keep_record=False)
    run.real_time_factor = duration / (time.perf_counter() - t0)
    return run


def _paired_replay(robot, calls: list, friction: float) -> dict[str, list[float]]:
    """Each hierarchy's tick time on the same recorded calls, interleaved call by call."""
    wbcs = {h: WholeBodyController(robot, WbcParameters(hierarchy=h)) for h in HIERARCHIES}
    times: dict[str, list[float]] = {h: [] for h in HIERARCHIES}
    for wbc in wbcs.values():
        wbc.set_friction(friction)
    for call_args, call_kwargs in calls:
        for h, wbc in wbcs.items():
            t0 = time.perf_counter()
            wbc.solve(*call_args, **call_kwargs)
            times[h].append(time.perf_counter() - t0)
    return times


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
    default = WbcParameters().hierarchy
    order = [default, *(h for h in HIERARCHIES if h != default)]
    runs = {h: _lockstep_run(robot, grid, trajectory, reference, duration, h) for h in order}
    main_run = runs[default]
    replay = _paired_replay(robot, main_run.wbc_calls, main_run.controller.wbc.friction)

    # Baselines in the same run: cold QPs on recorded calls, and the simulator alone.
    n_cold = 20 if args.quick else 60
    mpc_cold, wbc_cold = [], []
    for i in np.linspace(0, len(main_run.mpc_calls) - 1, min(n_cold, len(main_run.mpc_calls))).astype(int):
        (state, ref, t_ref), _ = main_run.mpc_calls[i]
        fresh = CentroidalMpc(robot.mass_kg, main_run.controller.mpc.inertia_body, main_run.controller.mpc.p)
        t1 = time.perf_counter()
        fresh.solve(state, ref, t_ref)
        mpc_cold.append(time.perf_counter() - t1)
    for i in np.linspace(0, len(main_run.wbc_calls) - 1, min(n_cold, len(main_run.wbc_calls))).astype(int):
        call_args, call_kwargs = main_run.wbc_calls[i]
        fresh = WholeBodyController(robot, main_run.controller.wbc.p)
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

    mpc, wbc = _stats(main_run.mpc_times), _stats(main_run.wbc_times)
    mpc_c, wbc_c = _stats(mpc_cold), _stats(wbc_cold)
    live = {h: _stats(r.wbc_times) for h, r in runs.items()}
    paired = {h: _stats(t) for h, t in replay.items()}
    rows = [("MPC solve (warm)", mpc, mpc_c, 5e-3), (f"WBC tick ({default})", wbc, wbc_c, 1e-3)]
    print(f"control benchmark: case1 crawl, {duration:.1f} s of sim time in lockstep "
          f"({'quick' if args.quick else 'full'}), default WBC hierarchy {default!r}")
    print(f"{'figure':<24}{'median ms':>11}{'p99 ms':>9}{'n':>7}{'cold median ms':>16}{'warm/cold':>11}"
          f"{'target ms':>11}")
    for name, s, cold, target in rows:
        print(f"{name:<24}{1e3 * s['median_s']:>11.3f}{1e3 * s['p99_s']:>9.3f}{s['n']:>7}"
              f"{1e3 * cold['median_s']:>16.3f}{s['median_s'] / cold['median_s']:>11.2f}{1e3 * target:>11.1f}")
    print(f"{'WBC hierarchy':<24}{'median ms':>11}{'p99 ms':>9}{'n':>7}{'QP ticks':>10}   (live: its own run; "
          f"replay: the {default} run's calls, interleaved)")
    for h in order:
        print(f"{h + ' live':<24}{1e3 * live[h]['median_s']:>11.3f}{1e3 * live[h]['p99_s']:>9.3f}{live[h]['n']:>7}"
              f"{runs[h].qp_tick_fraction:>10.1%}")
        print(f"{h + ' replay':<24}{1e3 * paired[h]['median_s']:>11.3f}{1e3 * paired[h]['p99_s']:>9.3f}"
              f"{paired[h]['n']:>7}")
    ratio = {kind: {q: figures["strict"][q] / figures["weighted"][q] for q in ("median_s", "p99_s")}
             for kind, figures in (("live", live), ("replay", paired))}
    print(f"{'strict / weighted':<24}{ratio['live']['median_s']:>11.2f}{ratio['live']['p99_s']:>9.2f}   live; "
          f"replay {ratio['replay']['median_s']:.2f} / {ratio['replay']['p99_s']:.2f}")
    rtf = main_run.real_time_factor
    print(f"{'real-time factor':<24}{rtf:>11.3f}   (sim alone {sim_rtf:.1f}: controller share "
          f"{1.0 - rtf / sim_rtf:.0%} of the loop; target >= 1)")
    figures = {
        "bench": "control", "median_s": wbc["median_s"], "p99_s": wbc["p99_s"], "wbc_hierarchy": default,
        "wbc_median_s": wbc["median_s"], "wbc_p99_s": wbc["p99_s"], "wbc_cold_median_s": wbc_c["median_s"],
        "mpc_median_s": mpc["median_s"], "mpc_p99_s": mpc["p99_s"], "mpc_cold_median_s": mpc_c["median_s"],
        "mpc_warm_over_cold": mpc["median_s"] / mpc_c["median_s"],
        "wbc_warm_over_cold": wbc["median_s"] / wbc_c["median_s"]}
    for h in order:
        figures |= {f"wbc_{h}_median_s": live[h]["median_s"], f"wbc_{h}_p99_s": live[h]["p99_s"],
                    f"wbc_{h}_qp_tick_fraction": runs[h].qp_tick_fraction,
                    f"wbc_{h}_replay_median_s": paired[h]["median_s"], f"wbc_{h}_replay_p99_s": paired[h]["p99_s"],
                    f"{h}_real_time_factor": runs[h].real_time_factor}
    figures |= {"wbc_strict_over_weighted_median": ratio["live"]["median_s"],
                "wbc_strict_over_weighted_p99": ratio["live"]["p99_s"],
                "wbc_strict_over_weighted_replay_median": ratio["replay"]["median_s"],
                "wbc_strict_over_weighted_replay_p99": ratio["replay"]["p99_s"],
                "real_time_factor": rtf, "sim_alone_real_time_factor": sim_rtf, "sim_time_s": duration,
                "quick": bool(args.quick)}
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
