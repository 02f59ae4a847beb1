"""The report of a `rebar demo` run: key numbers, figures and which part failed, as Markdown (report.md).

Everything comes from the run's summary (the dict written to summary.json): the stages with
their outcome, the per-trial records of experience accumulation (paper section VI), the plan,
the tracking numbers of the execution in the simulator (paper Fig. 8c) and the recorded bag.
A stage that did not run is reported as such, with its reason; no number is made up.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from statistics import median
from typing import Any

OK, FAILED, SKIPPED = "ok", "failed", "skipped"


@dataclass
class Stage:
    """One part of the demo run and how it ended (``status``: ok, failed or skipped)."""

    name: str
    status: str
    detail: str = ""
    wall_time_s: float | None = None

    def __post_init__(self) -> None:
        if self.status not in (OK, FAILED, SKIPPED):
            raise ValueError(f"stage {self.name}: status must be ok, failed or skipped, got {self.status!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def first_failure(stages: list[Stage]) -> Stage | None:
    """The first stage that failed (later ones are usually skipped because of it)."""
    return next((s for s in stages if s.status == FAILED), None)


def failure_line(stages: list[Stage]) -> str | None:
    """One line naming the failed part and why, or None when every stage that ran succeeded."""
    failed = first_failure(stages)
    if failed is None:
        return None
    reason = failed.detail.splitlines()[0] if failed.detail else "no reason given"
    return f"{failed.name} failed: {reason}"


def _finite(values: list[Any]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def accumulation_numbers(records: list[dict]) -> dict:
    """Key numbers of the trials (trials.jsonl records): trials to first success, success rate, timings.

    ``trials_to_first_success`` counts trials of this run up to and including the first that reached the
    goal (None when none did); TO times are over every attempted transition of every trial.
    """
    if not records:
        return {"trials": 0, "reached_goal": 0, "success_rate": None, "trials_to_first_success": None,
                "search_time_s": {"median": None, "max": None}, "to_time_s": {"min": None, "mean": None, "max": None},
                "subproblems": {"succeeded": 0, "failed": 0, "not_attempted": 0}, "best_path_cost": None}
    ordered = sorted(records, key=lambda r: r["index"])
    reached = [bool(r["reached_goal"]) for r in ordered]
    first = next((i for i, ok in enumerate(reached) if ok), None)
    searches = _finite([r["search_time_s"] for r in ordered])
    mins = _finite([r["to_time_s"]["min"] for r in ordered])
    maxs = _finite([r["to_time_s"]["max"] for r in ordered])
    attempted = [r["subproblems"]["succeeded"] + r["subproblems"]["failed"] for r in ordered]
    means = [(float(r["to_time_s"]["mean"]), n) for r, n in zip(ordered, attempted, strict=True)
             if r["to_time_s"]["mean"] is not None and math.isfinite(float(r["to_time_s"]["mean"])) and n > 0]
    costs = _finite([r.get("path_cost") for r in ordered])
    return {
        "trials": len(ordered),
        "reached_goal": sum(reached),
        "success_rate": sum(reached) / len(ordered),
        "trials_to_first_success": None if first is None else first + 1,
        "search_time_s": {"median": median(searches) if searches else None, "max": max(searches, default=None)},
        "to_time_s": {"min": min(mins, default=None), "max": max(maxs, default=None),
                      "mean": sum(m * n for m, n in means) / sum(n for _, n in means) if means else None},
        "subproblems": {key: sum(int(r["subproblems"][key]) for r in ordered)
                        for key in ("succeeded", "failed", "not_attempted")},
        "best_path_cost": min(costs, default=None),
    }


def _fmt(value: Any, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    """A number with its unit, or "n/a" where there is none."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value}{(' ' + unit) if unit else ''}"
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value * scale:.{digits}g}{(' ' + unit) if unit else ''}"


def _percent(value: float | None) -> str:
    return "n/a" if value is None else f"{100.0 * value:.0f} %"


def _key_numbers(summary: dict) -> list[tuple[str, str]]:
    acc = summary.get("accumulation") or accumulation_numbers([])
    plan = summary.get("plan") or {}
    execution = summary.get("execution") or {}
    tracking = execution.get("tracking") or {}
    bag = summary.get("bag") or {}
    rows = [
        ("Trials run", f"{acc['trials']} of {summary.get('trials_requested', 'n/a')} requested"),
        ("Trials to first success", _fmt(acc["trials_to_first_success"]) if acc["trials"] else "n/a (no trial ran)"),
        ("Success rate", f"{_percent(acc['success_rate'])} ({acc['reached_goal']} of {acc['trials']})"),
        ("Graph search time, median / max", f"{_fmt(acc['search_time_s']['median'], 'ms', 1e3)} / "
                                            f"{_fmt(acc['search_time_s']['max'], 'ms', 1e3)}"),
        ("TO time per transition, min / mean / max", " / ".join(_fmt(acc["to_time_s"][k], "s")
                                                                for k in ("min", "mean", "max"))),
        ("Subproblems solved / failed / not attempted", " / ".join(str(acc["subproblems"][k]) for k in
                                                                   ("succeeded", "failed", "not_attempted"))),
        ("Plan", f"{plan.get('transitions')} transitions, {_fmt(plan.get('duration_s'), 's')}, cost "
                 f"{_fmt(plan.get('cost'))}" if plan.get("success") else "n/a (no plan)"),
        ("Tracked to the end", f"{_fmt(execution.get('success'))} (code {execution.get('code_name', 'n/a')})"
         if execution else "n/a (not executed)"),
        ("Fell", (_fmt(execution.get("fell")) + (f" (measured base {execution['measured_fall']})"
                                                 if execution.get("measured_fall") else ""))
         if execution else "n/a (not executed)"),
        ("Control loop", _loop_line(execution) if execution else "n/a (not executed)"),
        ("Base position RMS (measured / controller)", f"{_fmt(tracking.get('base_position_rms_m'), 'mm', 1e3)} / "
                                                      f"{_fmt(execution.get('base_position_rms_m'), 'mm', 1e3)}"),
        ("Base position max error", _fmt(tracking.get("base_position_max_m"), "mm", 1e3)),
        ("Landings, max lateral error from the bar axis",
         f"{len(tracking.get('landings', []))} landings, {_fmt(tracking.get('max_landing_lateral_error_m'), 'mm', 1e3)}"
         if tracking else "n/a"),
        ("Start: stand-up feet vs. the plan's first knot", _fmt(execution.get("start_foot_offset_m"), "mm", 1e3)),
        ("Bag", f"{bag.get('path')} ({bag.get('message_count')} messages, {len(bag.get('topics', {}))} topics)"
         if bag.get("path") else "n/a (not recorded)"),
        ("Node parameters", _params_line(summary)),
    ]
    return rows


def _loop_line(execution: dict) -> str:
    """Ticks, missed ticks and computation p99 of the controller during the run (lockstep or real time)."""
    loop = execution.get("loop") or {}
    if not loop:
        return "n/a (no action result)"
    mode = "real time" if execution.get("real_time") else "lockstep"
    return (f"{mode}: {loop['ticks']} ticks, {execution.get('missed_ticks')} missed (skipped "
            f"{loop['skipped_ticks']}, over the period {loop['overrun_ticks']}), computation p99 "
            f"{_fmt(loop['tick_compute_p99_s'], 'ms', 1e3)}, WBC QP failures {loop['qp_failures']}")


def _params_line(summary: dict) -> str:
    """Where the nodes' parameter files came from: ``--params DIR`` (and which files it overrode) or installed."""
    if "params_dir" not in summary:
        return "n/a (not recorded)"
    installed = summary.get("installed_params_dir") or "config/params"
    if summary["params_dir"] is None:
        return f"installed ({installed})"
    overrides = ", ".join(summary.get("params_overrides") or []) or "no .yaml file"
    return f"--params {summary['params_dir']} ({overrides}); the other nodes: installed ({installed})"


def render_report(summary: dict, figures: dict[str, str | Path], out_dir: str | Path) -> str:
    """The Markdown text; figure paths are written relative to ``out_dir`` so the folder can be moved."""
    out_dir = Path(out_dir)
    stages = [Stage(**s) for s in summary.get("stages", [])]
    failure = failure_line(stages)
    lines = [f"# rebar demo: {summary.get('scenario', '?')} ({summary.get('grid_name', '?')})", ""]
    lines += ["**Result: every stage succeeded.**" if failure is None and stages else
              f"**Result: {failure}.**" if failure else "**Result: nothing ran.**", ""]
    lines += ["## Key numbers", "", "| | |", "|---|---|"]
    lines += [f"| {name} | {value} |" for name, value in _key_numbers(summary)]
    lines += ["", "## Stages", "", "| stage | outcome | wall time | detail |", "|---|---|---|---|"]
    for s in stages:
        detail = (s.detail.splitlines()[0] if s.detail else "").replace("|", "\\|")
        lines.append(f"| {s.name} | {s.status} | {_fmt(s.wall_time_s, 's')} | {detail} |")
    landings = ((summary.get("execution") or {}).get("tracking") or {}).get("landings") or []
    if landings:
        lines += ["", "## Landings", "", "| leg | planned (s) | touchdown (s) | bar | lateral error | position error |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {ld['leg']} | {ld['planned_time_s']:.3f} | {ld['touchdown_time_s']:.3f} | {ld['bar_id']} | "
                  f"{_fmt(ld['lateral_error_m'], 'mm', 1e3)} | {_fmt(ld['position_error_m'], 'mm', 1e3)} |"
                  for ld in landings]
    lines += ["", "## Figures", ""]
    if figures:
        for name, path in figures.items():
            rel = os.path.relpath(Path(path), out_dir)
            lines += [f"### {name.replace('_', ' ')}", "", f"![{name}]({rel})", ""]
    else:
        lines += ["No figure: no stage produced data to draw.", ""]
    if failure is not None:
        lines += ["## What failed", ""]
        for s in stages:
            if s.status != OK:
                lines.append(f"- **{s.name}** ({s.status}): {s.detail or 'no reason given'}")
        lines.append("")
    lines += ["Machine-readable numbers: `summary.json`; node logs: `logs/`.", ""]
    return "\n".join(lines)


def write_report(out_dir: str | Path, summary: dict, figures: dict[str, str | Path]) -> Path:
    """Write ``out_dir/report.md`` and return its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "report.md"
    path.write_text(render_report(summary, figures, out_dir))
    return path
