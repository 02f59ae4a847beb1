"""A parameter's documentation next to its default: a dataclass field's description, range and liveness.

``param(2500.0, "swing foot position gain, 1/s^2", low=0.0, live=True)`` is
``field(default=2500.0, metadata=...)``: the one place a parameter is described. The ROS nodes
(nodes/parameters.py) turn it into the parameter's descriptor; ``live`` says whether a change is applied
to the running node (``ros2 param set``) or needs a restart (the parameter is read-only).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

METADATA_KEY = "rebar_planner.param"


@dataclass(frozen=True)
class ParamDoc:
    """What a parameter is (with its unit), its closed range where one is known, and whether it is live."""

    description: str
    low: float | None = None
    high: float | None = None
    live: bool = False  # True: a change is applied to the running node; False: read once at start-up
    choices: tuple[str, ...] = ()  # a string parameter's allowed values


def doc(description: str, *, low: float | None = None, high: float | None = None, live: bool = False,
        choices: tuple[str, ...] = ()) -> dict[str, ParamDoc]:
    """Field metadata documenting a parameter: ``field(default=..., metadata=doc(...))``."""
    return {METADATA_KEY: ParamDoc(description, low, high, live, tuple(choices))}


def param(default: Any, description: str, *, low: float | None = None, high: float | None = None,
          live: bool = False, choices: tuple[str, ...] = ()) -> Any:
    """A dataclass field with its default and its documentation."""
    return field(default=default, metadata=doc(description, low=low, high=high, live=live, choices=choices))


def field_doc(f: dataclasses.Field) -> ParamDoc | None:
    """The documentation of a dataclass field, None when it has none."""
    return f.metadata.get(METADATA_KEY)
