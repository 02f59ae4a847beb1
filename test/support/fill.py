"""Fill any ROS message with pseudo-random values and compare two messages field by field."""

from __future__ import annotations

import array
import importlib
import random

import numpy as np
from rosidl_parser.definition import (
    AbstractNestedType,
    AbstractString,
    Array,
    BasicType,
    NamespacedType,
)

_INT_RANGES = {
    "int8": (-128, 127), "uint8": (0, 255), "int16": (-2**15, 2**15 - 1), "uint16": (0, 2**16 - 1),
    "int32": (-2**31, 2**31 - 1), "uint32": (0, 2**32 - 1), "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1),
    "octet": (0, 255), "char": (0, 255),
}


def message_class(namespaced: NamespacedType):
    module = importlib.import_module(".".join(namespaced.namespaces))
    return getattr(module, namespaced.name)


def _value(slot, rng: random.Random):
    if isinstance(slot, BasicType):
        t = slot.typename
        if t in ("float", "double", "long double"):
            return rng.uniform(-1e3, 1e3)
        if t == "boolean":
            return rng.random() < 0.5
        if t in _INT_RANGES:
            lo, hi = _INT_RANGES[t]
            return rng.randint(lo, hi) if t not in ("octet",) else bytes([rng.randint(0, 255)])
        raise TypeError(f"unsupported basic type {t}")
    if isinstance(slot, AbstractString):
        return "".join(rng.choice("abcdefghij_XYZ0123") for _ in range(rng.randint(0, 12)))
    if isinstance(slot, NamespacedType):
        return fill(message_class(slot)(), rng)
    raise TypeError(f"unsupported slot {slot}")


def fill(msg, rng: random.Random):
    """Set every field of ``msg`` (recursively) to random values; sequences get 0-4 elements."""
    for name, slot in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES, strict=True):
        if isinstance(slot, AbstractNestedType):
            n = slot.size if isinstance(slot, Array) else rng.randint(0, 4)
            values = [_value(slot.value_type, rng) for _ in range(n)]
            if isinstance(slot.value_type, BasicType) and slot.value_type.typename in ("double", "float"):
                values = np.array(values) if isinstance(slot, Array) else array.array("d", values)
            setattr(msg, name, values)
        else:
            setattr(msg, name, _value(slot, rng))
    return msg


def differences(a, b, path: str = "") -> list[str]:
    """Paths of the fields in which two messages differ."""
    if hasattr(a, "get_fields_and_field_types"):
        out = []
        for name in a.get_fields_and_field_types():
            out += differences(getattr(a, name), getattr(b, name), f"{path}.{name}" if path else name)
        return out
    if isinstance(a, (list, tuple, array.array, np.ndarray)):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += differences(x, y, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]
