"""The peer's rows of bench/to.py: medians of crocoddyl's solves, our medians as ratios of them, caveats."""

from __future__ import annotations

import numpy as np

# What the peer's problem (bench/peer_crocoddyl.py) lacks that ours has, printed under its rows so that the
# ratios are read for what they are.
PEER_LACKS = (
    "swing clearance from every bar and obstacle (ours: hard half-spaces, re-linearised with coal)",
    "landing coparameter on the bar (ours: a decision; the peer gets the point where ours landed)",
    "friction cone for FDDP (a cost there; hard only in CSQP), min stance force for FDDP (cost)",
    "stance foot roll bound, base tilt bound, joint position and velocity limits, torque limits",
    "a sampled x_des to track (the peer regularises to the start posture at rest) and the retries",
)
PEER_HAS = ("full rigid-body dynamics (ours: centroidal dynamics + kinematics); its time is the solve only "
            "(ours: the whole request, x_des included), its models' construction is the build column")


def row_stats(records: list[dict]) -> dict:
    """Median and p99 (s) over a peer row's converged solves, with how many converged and how well."""
    done = [r for r in records if r["converged"]]
    times = [r["time_s"] for r in done]

    def stat(values: list[float], q: float) -> float | None:
        """Percentile ``q``, None over no values."""
        return float(np.percentile(values, q)) if values else None

    return {"transitions": len(records), "converged": len(done), "median_s": stat(times, 50),
            "p99_s": stat(times, 99), "median_build_s": stat([r["build_s"] for r in records], 50),
            "median_iterations": stat([r["iterations"] for r in records], 50),
            "max_swing_error_m": max((r["swing_error_m"] for r in records), default=None),
            "max_friction_violation_n": max((r["friction_violation_n"] for r in records), default=None)}


def compare(peer: dict, ours: dict[str, dict]) -> dict:
    """Peer rows and, for each of our rows, its median over each peer row's median."""
    rows = {name: row_stats(records) for name, records in peer["rows"].items()}
    ratios = {mine: {name: (res["median_s"] / stats["median_s"]) if stats["median_s"] else None
                     for name, stats in rows.items()} for mine, res in ours.items()}
    return {"versions": peer.get("versions", {}), "rows": rows, "ratios": ratios, "lacks": list(PEER_LACKS)}


def _cell(value: float | None, fmt: str) -> str:
    """A table cell: the number, or '-' where there is none."""
    return format(value, fmt) if value is not None else "-"


def print_peer(comparison: dict, source_row: str, count: int) -> None:
    """The peer table, the ratio table and the caveats."""
    versions = comparison["versions"]
    print(f"\npeer on the {count} transitions {source_row} solved (crocoddyl {versions.get('crocoddyl', '?')}, "
          f"pinocchio {versions.get('pinocchio', '?')}; same start state, footholds, landing point, T, N)")
    print(f"{'peer':<20} {'converged':>9} {'median s':>9} {'p99 s':>8} {'iters':>6} {'build s':>8} "
          f"{'swing err m':>12} {'friction N':>11}")
    for name, st in comparison["rows"].items():
        print(f"{name:<20} {st['converged']:>4}/{st['transitions']:<4} {_cell(st['median_s'], '9.3f')} "
              f"{_cell(st['p99_s'], '8.3f')} {_cell(st['median_iterations'], '6.0f')} "
              f"{_cell(st['median_build_s'], '8.3f')} {_cell(st['max_swing_error_m'], '12.4f')} "
              f"{_cell(st['max_friction_violation_n'], '11.2f')}")
    names = list(comparison["rows"])
    print(f"{'ours / peer median':<20} " + " ".join(f"{n:>10}" for n in names))
    for mine, ratio in comparison["ratios"].items():
        print(f"{mine:<20} " + " ".join(f"{_cell(ratio[n], '10.2f')}" for n in names))
    print("fddp:warm starts from its solution of the previous step of the pass, moved to the new start; "
          "swing err: at the last knot; friction N: largest excess over |f_t| <= mu f_z; a peer solve that "
          "did not converge (csqp: KKT above our tolerance) is left out of its times, as our failures are")
    print(f"the peer has {PEER_HAS}; it lacks:")
    for item in PEER_LACKS:
        print(f"  - {item}")
