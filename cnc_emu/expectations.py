"""Evaluation of scenario expectations against a run's summary and its ending.

The scenario format and the meaning of every check are documented in :mod:`cnc_emu.scenario`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from cnc_emu.config import MachineConfig
from cnc_emu.scenario import (
    Expectation,
    Op,
    Outcome,
    OutcomeExpectation,
    RunStatus,
    fmt_value,
)


def evaluate(exp: Expectation, summary: Mapping[str, Any], machine: MachineConfig) -> Outcome:
    """Check one expectation against a run's summary, with bounds resolved on `machine`."""
    if exp.key not in summary:
        known = ", ".join(sorted(summary))
        return Outcome(exp.key, exp.text(), f"missing (summary has: {known})", False, exp.note)
    measured = summary[exp.key]
    bounds = [b.resolve(machine) for b in exp.bounds]
    values = _per_axis(measured, machine)
    ok = True
    for axis, value in values.items():
        bvals = [_bound_for(b, axis, exp.op, i) for i, b in enumerate(bounds)]
        ok = ok and _compare(value, exp.op, bvals, exp.tol)
    return Outcome(exp.key, _expected_text(exp, bounds), fmt_value(measured), ok, exp.note)


def _per_axis(measured: Any, machine: MachineConfig) -> dict[str | None, Any]:
    if isinstance(measured, Mapping):
        return dict(measured)
    if isinstance(measured, Sequence) and not isinstance(measured, str):
        names = machine.axis_names if len(measured) == len(machine.axis_names) else None
        if names is None:
            return {str(i): v for i, v in enumerate(measured)}
        return dict(zip(names, measured))
    return {None: measured}


def _bound_for(bound: Any, axis: str | None, op: Op, index: int) -> Any:
    if not isinstance(bound, dict):
        return bound
    if axis in bound:
        return bound[axis]
    # scalar measurement (or unknown axis) against per-axis bounds: the strictest bound
    if op is Op.LE or (op is Op.BETWEEN and index == 1):
        return min(bound.values())
    if op is Op.GE or (op is Op.BETWEEN and index == 0):
        return max(bound.values())
    vals = set(bound.values())
    return vals.pop() if len(vals) == 1 else float("nan")


def _compare(value: Any, op: Op, bounds: list[Any], tol: float) -> bool:
    if op is Op.EQ:
        b = bounds[0]
        if isinstance(b, bool) or isinstance(value, bool):
            return value is b or value == b
        if isinstance(b, str) or isinstance(value, str):
            return str(value) == str(b)
        v = _number(value)
        return v is not None and abs(v - float(b)) <= tol
    v = _number(value)
    if v is None:
        return False
    if op is Op.LE:
        return v <= float(bounds[0])
    if op is Op.GE:
        return v >= float(bounds[0])
    return float(bounds[0]) <= v <= float(bounds[1])


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(v) else v


def _expected_text(exp: Expectation, bounds: list[Any]) -> str:
    resolved = [fmt_value(b) for b in bounds]
    written = exp.text()
    if all(b.ref is None for b in exp.bounds):
        return written
    if exp.op is Op.BETWEEN:
        return f"{written} = [{resolved[0]}, {resolved[1]}]"
    return f"{written} = {resolved[0]}"


def evaluate_outcome(
    expected: OutcomeExpectation | None,
    fault: Mapping[str, Any] | None,
) -> list[Outcome]:
    """Check how a run ended. `fault` is None for a clean finish, else a mapping with ``kind``,
    and where known ``node``, ``latency_periods`` and ``message``."""
    measured_status = RunStatus.FAULT if fault else RunStatus.COMPLETED
    if expected is None:
        expected = OutcomeExpectation(RunStatus.COMPLETED)
    status_text = measured_status.value
    if fault:
        status_text += f" ({fault.get('kind', '?')}: {fault.get('message', '')})".replace(
            ": )", ")"
        )
    out = [
        Outcome(
            "outcome.status",
            expected.status.value,
            status_text,
            measured_status is expected.status,
        )
    ]
    if expected.status is not RunStatus.FAULT:
        return out
    fault = fault or {}
    if expected.fault is not None:
        kind = str(fault.get("kind", "")) if fault else ""
        out.append(
            Outcome("outcome.fault", expected.fault, kind or "-", _same_kind(kind, expected.fault))
        )
    if expected.node is not None:
        node = fault.get("node")
        out.append(
            Outcome("outcome.node", str(expected.node), fmt_value(node), node == expected.node)
        )
    if expected.within_periods is not None:
        lat = _number(fault.get("latency_periods"))
        ok = lat is not None and lat <= expected.within_periods
        out.append(
            Outcome(
                "outcome.latency_periods",
                f"≤ {expected.within_periods:g}",
                fmt_value(lat) if lat is not None else "unknown",
                ok,
            )
        )
    return out


def _same_kind(measured: str, expected: str) -> bool:
    def norm(s: str) -> str:
        s = s.rsplit(".", 1)[-1]  # "FaultKind.FOLLOWING_ERROR" -> "FOLLOWING_ERROR"
        return re.sub(r"[^a-z0-9]", "", s.lower())

    return bool(measured) and norm(measured) == norm(expected)
