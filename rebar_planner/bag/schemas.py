"""Message definitions and type hashes for MCAP schemas, from the installed interface files.

rosbag2 stores each topic type's full ``ros2msg`` text: the type's ``.msg`` file followed by
every dependency, each introduced by a line of 80 ``=`` and ``MSG: pkg/Type``, dependencies in
sorted order, depth first, each once (rosbag2_cpp ``LocalMessageDefinitionSource``). The type
hash (``RIHS01_...``) comes from the type description JSON next to the ``.msg`` file.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

from rebar_planner.bag.errors import BagError

SEPARATOR = "=" * 80 + "\n"
_TYPE_NAME = re.compile(r"^([A-Za-z0-9_]+)/(?:msg/)?([A-Za-z0-9_]+)$")
# First word of a line followed by blanks: a field's type (rosbag2's MSG_FIELD_TYPE_REGEX).
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string",
}  # fmt: skip


def ament_prefixes() -> list[Path]:
    """Where interface packages are installed: ``AMENT_PREFIX_PATH``, then this interpreter's prefix."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return prefixes


def split_type_name(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, Type)."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return match.group(1), match.group(2)


def interface_file(type_name: str, suffix: str) -> Path:
    """The installed ``share/<pkg>/msg/<Type><suffix>`` file of a message type."""
    package, name = split_type_name(type_name)
    for prefix in ament_prefixes():
        path = prefix / "share" / package / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    searched = ", ".join(str(p) for p in ament_prefixes())
    raise BagError(f"no {name}{suffix} for {type_name} under share/{package}/msg in {searched}")


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        word = match.group(1)
        if word in _PRIMITIVES:
            continue
        found.add(word if "/" in word else f"{package}/{word}")
    return sorted(found)


@functools.cache
def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` text of a type, as ``ros2 bag record`` writes it into the MCAP schema."""
    seen: set[str] = set()

    def expand(name: str) -> str:
        package, _ = split_type_name(name)
        text = interface_file(name, ".msg").read_text()
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + SEPARATOR + f"MSG: {dep}\n" + expand(dep)
        return text

    return expand(type_name)


@functools.cache
def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_...`` hash of a type, from its installed type description JSON ("" if none)."""
    package, name = split_type_name(type_name)
    try:
        path = interface_file(type_name, ".json")
    except BagError:
        return ""
    wanted = f"{package}/msg/{name}"
    for entry in json.loads(path.read_text()).get("type_hashes", []):
        if entry.get("type_name") == wanted:
            return entry["hash_string"]
    return ""
