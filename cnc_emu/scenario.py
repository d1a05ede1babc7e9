"""Acceptance scenarios: a TOML file that names a run and what its results must satisfy.

A scenario runs one program on one machine with every combination of the listed planners and
mappers, optionally through a link to the emulated drives, and checks expectations on the summary
JSON keys (docs/contracts.md) and on how the run ended (clean finish, or a fault detected in time).

Schema (every key not listed here is an error naming the key and the file)::

    name = "star-tfss"                      # optional; default: the file's stem
    description = "paper §5.1 star"         # optional, free text
    program = "../gcode_samples/star.ngc"   # required; relative to the scenario file
    machine = "paper-star"                  # preset name or TOML path (relative to the file);
                                            # default "default"
    planners = ["tfss", "scd"]              # required; a list or one string
    mappers = ["exact"]                     # optional; default ["exact"]
    link = "none"                           # optional; "none" (default), "virtual", ...
    inject = "fault_node=2@0.5s"            # optional fault-injection string, passed to the link

    [overrides]                             # optional; dotted machine keys (config.with_overrides)
    "machine.max_feed" = 100.0
    "axes.*.max_accel" = 500.0

    [[expect]]                              # zero or more; each names one summary key
    key = "max_chord_error_mm"              # any key of the summary JSON, or events.KIND
    le = "machine.chord_tolerance"          # exactly one of le, ge, eq, between
    planners = ["tfss"]                     # optional: only for these planners
    mappers = ["exact"]                     # optional: only for these mappers
    note = "chord error within δ"           # optional, shown in the report

    [[expect]]
    key = "max_axis_jerk"
    le = "1.05 * axes.*.max_jerk"

    [[expect]]
    key = "frames_lost"
    eq = 0
    tol = 0                                 # optional with eq: absolute tolerance for numbers

    [[expect]]
    key = "machining_time_s"
    between = [1.9, 2.1]

    [outcome]                               # optional: how the run must end
    status = "fault"                        # "completed" (clean finish) or "fault"
    fault = "following_error"               # optional, with status = "fault": fault kind
    node = 2                                # optional: the drive node that faulted
    within_periods = 3                      # optional: detection latency bound, in periods

Bounds are numbers, strings (for ``eq`` on text keys such as ``link``), booleans, or references
to the machine after overrides: ``"REF"``, ``"FACTOR * REF"`` or ``"REF * FACTOR"`` where REF is
``machine.KEY``, ``drives.KEY``, ``axes.A.KEY``, ``axes.A.drive.KEY`` or ``axes.*.KEY`` /
``axes.*.drive.KEY`` (one bound per configured axis).
A summary value that is a list (one value per configured axis, x y z order) or a mapping by axis
name is checked axis by axis; a scalar summary value against a per-axis bound uses the strictest
axis bound (the smallest for ``le``, the largest for ``ge``).

Program events count as keys ``events.KIND`` (``events.end``, ``events.tool``,
``events.spindle``, ``events.coolant``, ``events.pause``, ``events.message``): how many of them
the run passed, e.g. ``key = "events.end"`` with ``eq = 1`` for a run that reached M2/M30.

Without an ``[outcome]`` table a run that ends in a fault fails the scenario.
This module loads and validates; :mod:`cnc_emu.expectations` evaluates, :mod:`cnc_emu.testing` runs.
"""

from __future__ import annotations

import enum
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

from cnc_emu.config import AxisConfig, AxisDriveConfig, DrivesConfig, MachineConfig, preset_names
from cnc_emu.errors import CncEmuError, ConfigError

TOP_KEYS = (
    "name",
    "description",
    "program",
    "machine",
    "planners",
    "mappers",
    "link",
    "inject",
    "overrides",
    "expect",
    "outcome",
)
EXPECT_KEYS = ("key", "le", "ge", "eq", "between", "tol", "planners", "mappers", "note")
OUTCOME_KEYS = ("status", "fault", "node", "within_periods")
_OPS = ("le", "ge", "eq", "between")
_MACHINE_FIELDS = tuple(
    f.name
    for f in fields(MachineConfig)
    if f.name
    not in (
        "axes",
        "drives",
        "planning",
        "name",
        "source",
        "tool_table",
        "tool_table_units",
        "subroutine_path",
    )  # nested or descriptive
)
_AXIS_FIELDS = tuple(f.name for f in fields(AxisConfig) if f.name != "drive")
_AXIS_DRIVE_FIELDS = tuple(f.name for f in fields(AxisDriveConfig))
_DRIVES_FIELDS = tuple(f.name for f in fields(DrivesConfig))
_REF_RE = re.compile(
    r"^\s*(?:(?P<f1>[-+0-9.eE]+)\s*\*\s*)?(?P<ref>[A-Za-z_*][A-Za-z0-9_.*]*)"
    r"(?:\s*\*\s*(?P<f2>[-+0-9.eE]+))?\s*$"
)


class Op(enum.Enum):
    """Comparison of a measured value against its bound."""

    LE = "le"
    GE = "ge"
    EQ = "eq"
    BETWEEN = "between"


class RunStatus(enum.Enum):
    """How a run ended."""

    COMPLETED = "completed"
    FAULT = "fault"


Scalar = float | str | bool


@dataclass(frozen=True, slots=True)
class Bound:
    """A literal value, or ``factor * REF`` where REF is a dotted machine key."""

    literal: Scalar | None = None
    ref: str | None = None  # e.g. "machine.chord_tolerance", "axes.*.max_jerk"
    factor: float = 1.0

    def resolve(self, machine: MachineConfig) -> Scalar | dict[str, float]:
        """The bound's value on `machine`: a scalar, or one value per axis for ``axes.*``."""
        if self.ref is None:
            assert self.literal is not None
            return self.literal
        parts = self.ref.split(".")
        if parts[0] == "machine":
            return self.factor * float(getattr(machine, parts[1]))
        if parts[0] == "drives":
            return self.factor * float(getattr(machine.drives, parts[1]))
        axes = machine.axis_names if parts[1] == "*" else (parts[1],)
        out = {}
        for a in axes:
            if a not in machine.axes:
                raise ConfigError(
                    f"axis {a!r} is not configured", file=machine.source, key=self.ref
                )
            obj = machine.axes[a].drive if parts[2] == "drive" else machine.axes[a]
            out[a] = self.factor * float(getattr(obj, parts[-1]))
        return out if parts[1] == "*" else out[parts[1]]

    def text(self) -> str:
        """The bound as written in the scenario."""
        if self.ref is None:
            return fmt_value(self.literal)
        return self.ref if self.factor == 1.0 else f"{self.factor:g}·{self.ref}"


@dataclass(frozen=True, slots=True)
class Expectation:
    """One check of a summary key."""

    key: str
    op: Op
    bounds: tuple[Bound, ...]  # one, or (low, high) for BETWEEN
    tol: float = 0.0  # absolute tolerance for EQ on numbers
    planners: tuple[str, ...] | None = None
    mappers: tuple[str, ...] | None = None
    note: str = ""

    def applies(self, planner: str, mapper: str) -> bool:
        """Whether this expectation is checked for the run with `planner` and `mapper`."""
        return (self.planners is None or planner in self.planners) and (
            self.mappers is None or mapper in self.mappers
        )

    def text(self) -> str:
        """The expectation as a short formula, e.g. ``≤ 1.05·axes.*.max_jerk``."""
        if self.op is Op.BETWEEN:
            return f"in [{self.bounds[0].text()}, {self.bounds[1].text()}]"
        sym = {Op.LE: "≤", Op.GE: "≥", Op.EQ: "="}[self.op]
        tol = f" ± {self.tol:g}" if self.op is Op.EQ and self.tol else ""
        return f"{sym} {self.bounds[0].text()}{tol}"


@dataclass(frozen=True, slots=True)
class OutcomeExpectation:
    """How the run must end."""

    status: RunStatus
    fault: str | None = None
    node: int | None = None
    within_periods: float | None = None


@dataclass(frozen=True, slots=True)
class Scenario:
    """A validated scenario file."""

    name: str
    program: Path
    machine: str  # preset name or absolute path
    planners: tuple[str, ...]
    mappers: tuple[str, ...] = ("exact",)
    link: str = "none"
    inject: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    expectations: tuple[Expectation, ...] = ()
    outcome: OutcomeExpectation | None = None
    description: str = ""
    source: str = "<memory>"


@dataclass(frozen=True, slots=True)
class Outcome:
    """The result of one expectation on one run."""

    label: str  # what was checked, e.g. "max_chord_error_mm" or "outcome.status"
    expected: str
    measured: str
    passed: bool
    note: str = ""


# ---------------------------------------------------------------------------------------------
# loading


def load_scenario(
    source: str | Path | Mapping[str, Any], *, base_dir: Path | None = None
) -> Scenario:
    """Read and validate a scenario from a TOML path or an already parsed mapping.

    Relative program and machine paths resolve against the scenario file's folder (for a
    mapping: `base_dir`, default the current directory).
    """
    if isinstance(source, Mapping):
        data, file = source, "<memory>"
        base = Path(base_dir) if base_dir is not None else Path.cwd()
        default_name = "scenario"
    else:
        path = Path(source)
        file = str(path)
        if not path.is_file():
            raise ConfigError("no such scenario file", file=file)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"invalid TOML: {exc}", file=file) from exc
        base = Path(base_dir) if base_dir is not None else path.parent
        default_name = path.stem
    return _scenario_from_dict(data, file, base, default_name)


def _scenario_from_dict(
    data: Mapping[str, Any], file: str, base: Path, default_name: str
) -> Scenario:
    _known(data, TOP_KEYS, "", file)
    if "program" not in data:
        raise ConfigError("missing required key", file=file, key="program")
    if "planners" not in data:
        raise ConfigError("missing required key", file=file, key="planners")
    program = base / _string(data["program"], "program", file)
    machine = _string(data.get("machine", "default"), "machine", file)
    if machine not in preset_names():
        machine = str(base / machine)
    link = _string(data.get("link", "none"), "link", file)
    inject = data.get("inject")
    if inject is not None:
        inject = _string(inject, "inject", file)
        if link == "none":
            raise ConfigError(
                "fault injection needs a link (link = 'virtual')", file=file, key="inject"
            )
        _check_inject(inject, file)
    overrides = data.get("overrides", {})
    if not isinstance(overrides, Mapping):
        raise ConfigError("expected a table", file=file, key="overrides")
    for k, v in overrides.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"expected a number, got {v!r}", file=file, key=f"overrides.{k}")
    raw_expect = data.get("expect", [])
    if isinstance(raw_expect, Mapping):
        raw_expect = [raw_expect]
    if not isinstance(raw_expect, list):
        raise ConfigError("expected an array of tables [[expect]]", file=file, key="expect")
    expectations = tuple(_expectation(e, i, file) for i, e in enumerate(raw_expect))
    outcome = _outcome(data["outcome"], file) if "outcome" in data else None
    if outcome is not None and outcome.status is RunStatus.FAULT and link == "none":
        raise ConfigError("a fault outcome needs a link", file=file, key="outcome.status")
    return Scenario(
        name=_string(data.get("name", default_name), "name", file),
        description=_string(data.get("description", ""), "description", file),
        program=program,
        machine=machine,
        planners=_names(data["planners"], "planners", file),
        mappers=_names(data.get("mappers", ["exact"]), "mappers", file),
        link=link,
        inject=inject,
        overrides=MappingProxyType(dict(overrides)),
        expectations=expectations,
        outcome=outcome,
        source=file,
    )


def _check_inject(text: str, file: str) -> None:
    """Validate an injection string with the link's own parser (``link.spec.parse_inject``)."""
    from cnc_emu.link.spec import parse_inject

    try:
        parse_inject(text)
    except CncEmuError as exc:
        raise ConfigError(str(exc), file=file, key="inject") from exc


def _expectation(e: Any, index: int, file: str) -> Expectation:
    where = f"expect[{index}]"
    if not isinstance(e, Mapping):
        raise ConfigError("expected a table", file=file, key=where)
    _known(e, EXPECT_KEYS, where, file)
    if "key" not in e:
        raise ConfigError("missing required key", file=file, key=f"{where}.key")
    key = _string(e["key"], f"{where}.key", file)
    ops = [k for k in _OPS if k in e]
    if len(ops) != 1:
        raise ConfigError(
            f"needs exactly one of {', '.join(_OPS)} (got {len(ops)})", file=file, key=where
        )
    op = Op(ops[0])
    raw = e[ops[0]]
    if op is Op.BETWEEN:
        if not isinstance(raw, list) or len(raw) != 2:
            raise ConfigError("expected [low, high]", file=file, key=f"{where}.between")
        bounds = tuple(_bound(b, f"{where}.between", file) for b in raw)
    else:
        bounds = (_bound(raw, f"{where}.{op.value}", file),)
    if op is not Op.EQ and any(isinstance(b.literal, str | bool) for b in bounds):
        raise ConfigError(
            "text or boolean bounds only with eq", file=file, key=f"{where}.{op.value}"
        )
    tol = 0.0
    if "tol" in e:
        if op is not Op.EQ:
            raise ConfigError("tol only with eq", file=file, key=f"{where}.tol")
        tol = e["tol"]
        if isinstance(tol, bool) or not isinstance(tol, int | float) or tol < 0:
            raise ConfigError("expected a non-negative number", file=file, key=f"{where}.tol")
    return Expectation(
        key=key,
        op=op,
        bounds=bounds,
        tol=float(tol),
        planners=_names(e["planners"], f"{where}.planners", file) if "planners" in e else None,
        mappers=_names(e["mappers"], f"{where}.mappers", file) if "mappers" in e else None,
        note=_string(e.get("note", ""), f"{where}.note", file),
    )


def _bound(raw: Any, key: str, file: str) -> Bound:
    if isinstance(raw, bool | int | float):
        return Bound(literal=raw if isinstance(raw, bool) else float(raw))
    if not isinstance(raw, str):
        raise ConfigError(
            f"expected a number, text or machine reference, got {raw!r}", file=file, key=key
        )
    m = _REF_RE.match(raw)
    if m and _valid_ref(m["ref"]) and not (m["f1"] and m["f2"]):
        factor_text = m["f1"] or m["f2"]
        try:
            factor = float(factor_text) if factor_text else 1.0
        except ValueError as exc:
            raise ConfigError(f"bad factor in {raw!r}", file=file, key=key) from exc
        return Bound(ref=m["ref"], factor=factor)
    if any(raw.startswith(p) for p in ("machine.", "axes.", "drives.")) or "*" in raw:
        raise ConfigError(
            f"unknown machine reference {raw!r} (machine.KEY, drives.KEY, axes.A.KEY, axes.*.KEY)",
            file=file,
            key=key,
        )
    return Bound(literal=raw)


def _valid_ref(ref: str) -> bool:
    parts = ref.split(".")
    if parts[0] == "machine" and len(parts) == 2:
        return parts[1] in _MACHINE_FIELDS
    if parts[0] == "drives" and len(parts) == 2:
        return parts[1] in _DRIVES_FIELDS
    if parts[0] == "axes" and len(parts) == 3:
        return parts[1] in ("x", "y", "z", "*") and parts[2] in _AXIS_FIELDS
    if parts[0] == "axes" and len(parts) == 4 and parts[2] == "drive":
        return parts[1] in ("x", "y", "z", "*") and parts[3] in _AXIS_DRIVE_FIELDS
    return False


def _outcome(o: Any, file: str) -> OutcomeExpectation:
    if not isinstance(o, Mapping):
        raise ConfigError("expected a table", file=file, key="outcome")
    _known(o, OUTCOME_KEYS, "outcome", file)
    if "status" not in o:
        raise ConfigError("missing required key", file=file, key="outcome.status")
    try:
        status = RunStatus(o["status"])
    except ValueError as exc:
        known = ", ".join(s.value for s in RunStatus)
        raise ConfigError(f"expected one of {known}", file=file, key="outcome.status") from exc
    if status is RunStatus.COMPLETED and any(k in o for k in ("fault", "node", "within_periods")):
        raise ConfigError("fault details need status = 'fault'", file=file, key="outcome")
    node = o.get("node")
    if node is not None and (isinstance(node, bool) or not isinstance(node, int) or node < 1):
        raise ConfigError("expected a node id ≥ 1", file=file, key="outcome.node")
    within = o.get("within_periods")
    if within is not None and (
        isinstance(within, bool) or not isinstance(within, int | float) or within < 0
    ):
        raise ConfigError("expected a non-negative number", file=file, key="outcome.within_periods")
    fault = o.get("fault")
    return OutcomeExpectation(
        status=status,
        fault=_string(fault, "outcome.fault", file) if fault is not None else None,
        node=node,
        within_periods=float(within) if within is not None else None,
    )


def _known(table: Mapping[str, Any], allowed: tuple[str, ...], prefix: str, file: str) -> None:
    for k in table:
        if k not in allowed:
            key = f"{prefix}.{k}" if prefix else k
            raise ConfigError(f"unknown key (known: {', '.join(allowed)})", file=file, key=key)


def _string(v: Any, key: str, file: str) -> str:
    if not isinstance(v, str):
        raise ConfigError(f"expected a string, got {v!r}", file=file, key=key)
    return v


def _names(v: Any, key: str, file: str) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
        raise ConfigError("expected a non-empty list of names", file=file, key=key)
    return tuple(v)


def fmt_value(v: Any) -> str:
    """A summary value or bound as short text (6 significant digits, lists and mappings)."""
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k}: {fmt_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, Sequence) and not isinstance(v, str):
        return "[" + ", ".join(fmt_value(x) for x in v) + "]"
    if hasattr(v, "item"):  # numpy scalar
        return fmt_value(v.item())
    return str(v)
