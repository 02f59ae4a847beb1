"""YAML text in the block style yaml-cpp emits, so our metadata reads like ``ros2 bag record``'s.

Only what rosbag2 metadata needs: mappings, sequences, strings, integers, booleans and null.
Parsing goes through PyYAML (``yaml.safe_load``); this module only writes.
"""

from __future__ import annotations

import json
import re
from typing import Any

_PLAIN = re.compile(r"^[A-Za-z_/][A-Za-z0-9_/.\-]*$")
_RESERVED = {"true", "false", "null", "yes", "no", "on", "off", "y", "n", "~"}


def scalar(value: Any) -> str:
    """One scalar as yaml-cpp writes it: plain where safe, double-quoted otherwise."""
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        if _PLAIN.match(value) and value.lower() not in _RESERVED:
            return value
        return json.dumps(value)
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as a YAML scalar")


def _mapping(node: dict[str, Any], indent: int) -> list[str]:
    pad = " " * indent
    lines: list[str] = []
    for key, value in node.items():
        if isinstance(value, dict) and value:
            lines.append(f"{pad}{key}:")
            lines += _mapping(value, indent + 2)
        elif isinstance(value, list) and value:
            lines.append(f"{pad}{key}:")
            lines += _sequence(value, indent + 2)
        elif isinstance(value, list):
            lines += [f"{pad}{key}:", f"{pad}  []"]
        elif isinstance(value, dict):
            lines.append(f"{pad}{key}: {{}}")
        else:
            lines.append(f"{pad}{key}: {scalar(value)}")
    return lines


def _sequence(items: list[Any], indent: int) -> list[str]:
    pad = " " * indent
    lines: list[str] = []
    for item in items:
        if isinstance(item, dict) and item:
            block = _mapping(item, indent + 2)
            block[0] = pad + "- " + block[0][indent + 2 :]
            lines += block
        else:
            lines.append(f"{pad}- {scalar(item)}")
    return lines


def dump(node: dict[str, Any] | list[Any]) -> str:
    """A whole document (a mapping or a sequence) without a trailing newline, like ``YAML::Dump``."""
    lines = _sequence(node, 0) if isinstance(node, list) else _mapping(node, 0)
    return "\n".join(lines)
