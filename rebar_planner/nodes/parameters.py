"""ROS parameters from the core parameter dataclasses: declared with descriptors, read back, tuned live.

:class:`NodeParameters` declares every field of a (possibly nested) parameter dataclass under a prefix
(``wbc.kp_swing``) with a ``ParameterDescriptor`` built from the field's documentation
(core/params_doc.py): its description, a ``FloatingPointRange``/``IntegerRange`` where one is known, and
``read_only`` unless the field is live. It reads the values back into the dataclass (validated as the
dataclass validates itself). A ``ros2 param set`` of a live parameter is validated (type and range by rclpy,
then the dataclass's own checks) and handed to the group's ``on_change`` with the new dataclass; a read-only
one is refused by rclpy, the reason in the descriptor's ``additional_constraints``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from rebar_planner.core.params_doc import ParamDoc, field_doc

READ_ONLY_REASON = "read-only: read once at start-up; restart the node to change it"
LIVE_NOTE = "live: a change is validated and applied to the running node"
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1


def descriptor(doc: ParamDoc, integer: bool = False) -> ParameterDescriptor:
    """The ROS descriptor of a documented parameter: description, range, read-only unless live."""
    constraints = [LIVE_NOTE if doc.live else READ_ONLY_REASON]
    if doc.choices:
        constraints.append(f"one of: {', '.join(doc.choices)}")
    result = ParameterDescriptor(description=doc.description, additional_constraints="; ".join(constraints),
                                 read_only=not doc.live)
    if doc.low is not None or doc.high is not None:
        if integer:
            result.integer_range = [IntegerRange(
                from_value=_INT_MIN if doc.low is None else int(doc.low),
                to_value=_INT_MAX if doc.high is None else int(doc.high), step=1)]
        else:
            result.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if doc.low is None else float(doc.low),
                to_value=math.inf if doc.high is None else float(doc.high), step=0.0)]
    return result


def ros_value(value: Any) -> Any:
    """A dataclass value as a ROS parameter value: a tuple becomes a list (of floats, or of strings)."""
    if isinstance(value, tuple):
        return [x if isinstance(x, str) else float(x) for x in value]
    return value


def _from_ros(value: Any, default: Any) -> Any:
    """A ROS parameter value in the dataclass's form: a list back into a tuple."""
    return tuple(value) if isinstance(default, tuple) else value


def validated(value: Any) -> Any:
    """``value`` after its own ``validate()`` (when it has one; ``__post_init__`` checks ran already)."""
    check = getattr(value, "validate", None)
    if callable(check):
        check()
    return value


def _replace(obj: Any, path: tuple[str, ...], new: Any) -> Any:
    """A copy of the dataclass ``obj`` with the field at ``path`` (nested names) set to ``new``."""
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: new})
    return dataclasses.replace(obj, **{path[0]: validated(_replace(getattr(obj, path[0]), path[1:], new))})


@dataclass
class _Group:
    """One declared dataclass: its prefix, the current value and what applies a change."""

    prefix: str
    value: Any
    on_change: Callable[[Any], None] | None


@dataclass(frozen=True)
class _Entry:
    """One declared parameter: its group (None: a plain parameter), its field path and documentation."""

    group: _Group | None
    path: tuple[str, ...]
    doc: ParamDoc
    default: Any
    on_change: Callable[[Any], None] | None = None  # a plain parameter's: applies a live change


class NodeParameters:
    """The documented parameters of one node and its on-set callback (validate, then apply live changes)."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._entries: dict[str, _Entry] = {}
        node.add_on_set_parameters_callback(self._on_set)

    @property
    def names(self) -> list[str]:
        """Every parameter declared through this object."""
        return list(self._entries)

    def declare(self, cls: type, prefix: str = "", *, exclude: tuple[str, ...] = (), fixed: dict | None = None,
                on_change: Callable[[Any], None] | None = None) -> Any:
        """Declare ``cls``'s fields as ``prefix + name`` (nested dataclasses as ``prefix + name.``) and return
        the dataclass of their values; ``exclude`` fields are not declared (``fixed`` gives them a value).
        ``on_change(new)`` applies a live change (raise ValueError to refuse it)."""
        fixed = dict(fixed or {})
        defaults = cls(**fixed)
        group = _Group(prefix, None, on_change)
        values = self._declare_fields(group, defaults, prefix, (), set(exclude))
        group.value = validated(cls(**values, **fixed))
        return group.value

    def declare_plain(self, name: str, default: Any, description: str, *, low: float | None = None,
                      high: float | None = None, live: bool = False, choices: tuple[str, ...] = (),
                      on_change: Callable[[Any], None] | None = None) -> Any:
        """Declare a parameter outside the dataclasses (``default``: a value or a ``Parameter.Type``) and return
        its value; a live one is read where it is used, or applied by ``on_change(value)`` (ValueError: refused)."""
        doc = ParamDoc(description, low, high, live, tuple(choices))
        integer = default is Parameter.Type.INTEGER or (isinstance(default, int) and not isinstance(default, bool))
        self._node.declare_parameter(name, default, descriptor(doc, integer))
        self._entries[name] = _Entry(None, (name,), doc, default, on_change)
        try:
            return self._node.get_parameter(name).value
        except ParameterUninitializedException:  # declared by type, given no value
            return None

    def refuse_unknown_overrides(self) -> None:
        """After every declaration: a ``--params-file`` or ``-p`` entry this node does not declare is a typo, which
        rclpy would ignore; refuse to start, naming it."""
        overrides = getattr(self._node, "_parameter_overrides", {})  # rclpy keeps no public list of them
        unknown = sorted(name for name in overrides
                         if not self._node.has_parameter(name) and not name.startswith("qos_overrides."))
        if unknown:
            raise ValueError(f"unknown parameter {unknown[0]!r}: {self._node.get_name()} does not declare it")

    def _declare_fields(self, group: _Group, defaults: Any, prefix: str, path: tuple[str, ...],
                        exclude: set[str]) -> dict[str, Any]:
        values = {}
        for f in dataclasses.fields(defaults):
            if f.name in exclude:
                continue
            default = getattr(defaults, f.name)
            name = prefix + f.name
            if dataclasses.is_dataclass(default):
                values[f.name] = validated(type(default)(**self._declare_fields(
                    group, default, name + ".", (*path, f.name), set())))
                continue
            doc = field_doc(f) or ParamDoc(f"{type(defaults).__name__}.{f.name}")
            integer = isinstance(default, int) and not isinstance(default, bool)
            self._node.declare_parameter(name, ros_value(default), descriptor(doc, integer))
            self._entries[name] = _Entry(group, (*path, f.name), doc, default)
            values[f.name] = _from_ros(self._node.get_parameter(name).value, default)
        return values

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a change that is not live or that the dataclass rejects; apply the others."""
        changed: dict[int, tuple[_Group, Any]] = {}
        for parameter in parameters:
            entry = self._entries.get(parameter.name)
            if entry is None:
                continue  # rclpy's own (use_sim_time), or being declared
            if not entry.doc.live:
                return SetParametersResult(successful=False, reason=f"{parameter.name}: {READ_ONLY_REASON}")
            if entry.doc.choices and parameter.value not in entry.doc.choices:
                return SetParametersResult(successful=False, reason=f"{parameter.name} must be one of "
                                           f"{', '.join(entry.doc.choices)}, got {parameter.value!r}")
            if entry.group is None:
                if entry.on_change is not None:
                    try:
                        entry.on_change(parameter.value)
                    except ValueError as exc:
                        return SetParametersResult(successful=False, reason=f"{parameter.name}: {exc}")
                continue
            group, current = changed.get(id(entry.group), (entry.group, entry.group.value))
            try:
                new = validated(_replace(current, entry.path, _from_ros(parameter.value, entry.default)))
            except (TypeError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=f"{parameter.name}: {exc}")
            changed[id(group)] = group, new
        for group, new in changed.values():
            try:
                if group.on_change is not None:
                    group.on_change(new)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            group.value = new
        return SetParametersResult(successful=True)
