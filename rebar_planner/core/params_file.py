"""The one reader of parameter files: a node's ``/**: ros__parameters:`` YAML into the core parameter dataclasses.

The files are the ones the nodes take with ``--params-file`` (config/params/*.yaml); core code and the
commands read them here, with one policy: a key that is neither a field of the dataclass (nested
dataclasses as nested mappings) nor one of the node's own parameters (``ignore``) is an error naming it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


def read_ros_parameters(path: str | Path) -> dict[str, Any]:
    """The ``/**: ros__parameters:`` mapping of a ROS 2 parameter file (nested groups as mappings)."""
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read parameters ({exc})") from None
    try:
        params = data["/**"]["ros__parameters"]
    except (KeyError, TypeError):
        raise ValueError(f"{path}: expected a '/**: ros__parameters:' mapping") from None
    if not isinstance(params, dict):
        raise ValueError(f"{path}: ros__parameters must be a mapping, got {params!r}")
    return params


def parameters_from_mapping(cls: type[T], mapping: Mapping[str, Any] | None, where: str = "",
                            ignore: Collection[str] = ()) -> T:
    """``cls`` from a parameter mapping: unknown keys (but ``ignore``) are errors naming the key (``where`` is
    the prefix shown, e.g. ``mode_graph.``); lists become tuples, a YAML integer a float field's float; the
    result is validated (``__post_init__``, and ``validate()`` where the dataclass has one)."""
    mapping = dict(mapping or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(mapping) - set(fields) - set(ignore))
    if unknown:
        raise ValueError(f"unknown parameter {where + unknown[0]!r} (allowed: {', '.join(sorted(fields))})")
    defaults = cls() if all(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
                            for f in fields.values()) else None
    values = {}
    for name, value in mapping.items():
        if name not in fields:
            continue
        default = getattr(defaults, name, None)
        if dataclasses.is_dataclass(default):
            if not isinstance(value, Mapping):
                raise ValueError(f"{where}{name} must be a mapping of parameters, got {value!r}")
            value = parameters_from_mapping(type(default), value, f"{where}{name}.")
        elif isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        elif isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        values[name] = value
    try:
        result = cls(**values)
    except TypeError as exc:
        raise ValueError(f"{where.rstrip('.') or cls.__name__}: {exc}") from None
    check = getattr(result, "validate", None)
    if callable(check):
        check()
    return result


def load_parameters(cls: type[T], path: str | Path, group: str | None = None, ignore: Collection[str] = ()) -> T:
    """``cls`` from a parameter file: its top level, or its ``group`` mapping; ``ignore``: the node's other keys."""
    params = read_ros_parameters(path)
    if group is not None:
        params = params.get(group) or {}
    try:
        return parameters_from_mapping(cls, params, f"{group}." if group else "", ignore)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
