"""Python API for acceptance tests: run a scenario, get its summaries, setpoints and outcomes.

    from cnc_emu.testing import assert_scenario, run_scenario

    def test_star():
        assert_scenario("scenarios/star.toml")

    def test_star_custom():
        res = run_scenario("scenarios/star.toml")
        case = res.case("tfss", "exact")
        assert case.summary["max_chord_error_mm"] <= 1e-4
        print(case.setpoints)        # the controller's setpoint arrays

The scenario format is documented in :mod:`cnc_emu.scenario`.
"""

from __future__ import annotations

import enum
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cnc_emu.config import MachineConfig, load_machine, with_overrides, with_tool_table
from cnc_emu.errors import CncEmuError, ConfigError
from cnc_emu.expectations import evaluate, evaluate_outcome
from cnc_emu.scenario import Outcome, Scenario, load_scenario

RunFn = Callable[..., Any]


@dataclass(frozen=True, slots=True)
class CaseResult:
    """One planner × mapper run of a scenario and the outcome of every expectation on it."""

    planner: str
    mapper: str
    summary: Mapping[str, Any]
    outcomes: tuple[Outcome, ...]
    setpoints: Any = None  # the controller's setpoint arrays (None if the run raised)
    events: tuple[Any, ...] = ()
    fault: Mapping[str, Any] | None = None  # kind, node, latency_periods, message
    error: str | None = None  # an exception that prevented the run from producing a result
    traceback: str | None = None  # for an unexpected exception (not a CncEmuError)
    wall_time_s: float = 0.0
    run: Any = None  # the RunResult itself

    @property
    def passed(self) -> bool:
        """Whether the run produced a result and every expectation held."""
        return self.error is None and all(o.passed for o in self.outcomes)

    @property
    def failures(self) -> tuple[Outcome, ...]:
        """The expectations that did not hold."""
        return tuple(o for o in self.outcomes if not o.passed)


@dataclass(frozen=True, slots=True)
class ScenarioResult:
    """Every case of one scenario."""

    scenario: Scenario
    machine: MachineConfig
    cases: tuple[CaseResult, ...]

    @property
    def passed(self) -> bool:
        """Whether every case passed."""
        return all(c.passed for c in self.cases)

    def case(self, planner: str, mapper: str | None = None) -> CaseResult:
        """The case run with `planner` (and `mapper`, default the first one listed)."""
        mapper = mapper or self.scenario.mappers[0]
        for c in self.cases:
            if c.planner == planner and c.mapper == mapper:
                return c
        raise KeyError(f"no case {planner}/{mapper} in scenario {self.scenario.name}")

    def report(self) -> str:
        """A plain-text table of expected against measured, one line per expectation."""
        lines = [
            f"scenario {self.scenario.name} ({self.scenario.source}): "
            + ("PASS" if self.passed else "FAIL")
        ]
        for c in self.cases:
            head = f"  {c.planner}/{c.mapper}"
            if c.error:
                lines.append(f"{head}: ERROR {c.error}")
            if c.traceback:
                lines.append(c.traceback)
            for o in c.outcomes:
                mark = "ok  " if o.passed else "FAIL"
                lines.append(f"{head}: {mark} {o.label} {o.expected} (measured {o.measured})")
        return "\n".join(lines)


def _default_runner() -> RunFn:
    from cnc_emu.controller import run_program

    return run_program


def run_scenario(
    source: str | Path | Mapping[str, Any] | Scenario,
    *,
    runner: RunFn | None = None,
    base_dir: Path | None = None,
    tool_table: str | Path | None = None,
    tool_table_units: str | None = None,
) -> ScenarioResult:
    """Run every planner × mapper of a scenario and evaluate its expectations.

    `runner` defaults to :func:`cnc_emu.controller.run_program` (same signature); tests may
    inject another. Errors in the scenario file raise ConfigError; an error raised by a run is
    recorded in its CaseResult (``error``) unless the scenario expects a fault and the error
    is a drive or link fault, which then counts as the fault. ``tool_table`` and
    ``tool_table_units`` override the machine's (``check --tool-table``).
    """
    scenario = source if isinstance(source, Scenario) else load_scenario(source, base_dir=base_dir)
    machine = with_tool_table(scenario_machine(scenario), tool_table, tool_table_units)
    if not scenario.program.is_file():
        raise ConfigError(
            f"no such program {scenario.program}", file=scenario.source, key="program"
        )
    run = runner or _default_runner()
    cases = []
    for planner in scenario.planners:
        for mapper in scenario.mappers:
            cases.append(_run_case(scenario, machine, planner, mapper, run))
    return ScenarioResult(scenario=scenario, machine=machine, cases=tuple(cases))


def scenario_machine(scenario: Scenario) -> MachineConfig:
    """The scenario's machine with its overrides; errors name the scenario file and key."""
    try:
        machine = load_machine(scenario.machine)
    except ConfigError as exc:
        raise ConfigError(str(exc), file=scenario.source, key="machine") from exc
    if not scenario.overrides:
        return machine
    try:
        return with_overrides(machine, scenario.overrides)
    except ConfigError as exc:
        key = f"overrides.{exc.key}" if exc.key else "overrides"
        raise ConfigError(exc.message, file=scenario.source, key=key) from exc


def _run_case(
    scenario: Scenario, machine: MachineConfig, planner: str, mapper: str, run: RunFn
) -> CaseResult:
    t0 = time.perf_counter()
    kwargs: dict[str, Any] = {"planner": planner, "mapper": mapper, "link": scenario.link}
    if scenario.inject is not None:
        kwargs["inject"] = scenario.inject
    try:
        result = run(str(scenario.program), machine, **kwargs)
    except CncEmuError as exc:
        wall = time.perf_counter() - t0
        from cnc_emu.errors import DriveFaultError, LinkError

        if isinstance(exc, DriveFaultError | LinkError) and scenario.outcome is not None:
            fault = fault_info(exc, machine.period)
            outcomes = tuple(evaluate_outcome(scenario.outcome, fault))
            return CaseResult(planner, mapper, {}, outcomes, fault=fault, wall_time_s=wall)
        return CaseResult(
            planner, mapper, {}, (), error=f"{type(exc).__name__}: {exc}", wall_time_s=wall
        )
    except Exception as exc:  # a crash is an error of this case, with its traceback
        wall = time.perf_counter() - t0
        tb = traceback.format_exc()
        return CaseResult(
            planner,
            mapper,
            {},
            (),
            error=f"{type(exc).__name__}: {exc}",
            traceback=tb,
            wall_time_s=wall,
        )
    wall = time.perf_counter() - t0
    summary = dict(getattr(result, "summary", None) or {})
    fault = fault_info(getattr(result, "fault", None), machine.period)
    events = tuple(getattr(result, "events", None) or ())
    measured = {**summary, **event_counts(events)}
    outcomes = [
        evaluate(e, measured, machine) for e in scenario.expectations if e.applies(planner, mapper)
    ]
    outcomes += evaluate_outcome(scenario.outcome, fault)
    return CaseResult(
        planner=planner,
        mapper=mapper,
        summary=summary,
        outcomes=tuple(outcomes),
        setpoints=getattr(result, "setpoints", None),
        events=events,
        fault=fault,
        wall_time_s=wall,
        run=result,
    )


def event_counts(events: Any) -> dict[str, int]:
    """``{"events.KIND": n}`` for every program event kind (0 when none was passed).

    `events` are the run's event records (``.event`` is a :class:`cnc_emu.gcode.program.Event`)
    or the events themselves; KIND is the event's ``kind`` (``end``, ``tool``, ``spindle``, ...).
    """
    from cnc_emu.gcode.program import EventKind

    counts = {f"events.{k.value}": 0 for k in EventKind}
    for rec in events:
        ev = getattr(rec, "event", rec)
        kind = getattr(ev, "kind", None)
        if isinstance(kind, enum.Enum):
            kind = kind.value
        if kind is None:
            continue
        key = f"events.{kind}"
        counts[key] = counts.get(key, 0) + 1
    return counts


def fault_info(fault: Any, period_s: float) -> dict[str, Any] | None:
    """Normalize a run's fault record (dataclass, mapping or exception) to a plain dict.

    Keys: ``kind`` (lower-case name), ``node``, ``latency_periods`` and ``message``; values
    the record does not carry are absent. Latency comes from the record's own
    ``latency_periods``, else from detection minus injection (periods or seconds).
    """
    if fault is None or fault is False:
        return None

    def get(*names: str) -> Any:
        for n in names:
            if isinstance(fault, Mapping) and n in fault:
                return fault[n]
            if hasattr(fault, n):
                return getattr(fault, n)
        return None

    out: dict[str, Any] = {}
    kind = get("kind", "fault_kind", "type")
    if isinstance(kind, enum.Enum):
        kind = kind.name.lower()
    if kind is None and isinstance(fault, BaseException):
        kind = type(fault).__name__
    out["kind"] = str(kind) if kind is not None else "unknown"
    node = get("node", "node_id")
    if node is not None:
        out["node"] = int(node)
    latency = get("latency_periods", "detection_latency_periods")
    if latency is None:
        det, inj = get("detected_period"), get("injected_period", "onset_period")
        if det is not None and inj is not None:
            latency = det - inj
    if latency is None:
        det, inj = get("detected_t", "detected_at_s", "t"), get("injected_t", "onset_t")
        if det is not None and inj is not None and period_s > 0:
            latency = (det - inj) / period_s
    if latency is not None:
        out["latency_periods"] = float(latency)
    msg = get("message")
    if msg is None and isinstance(fault, BaseException):
        msg = str(fault)
    if msg is not None:
        out["message"] = str(msg)
    return out


def assert_scenario(
    source: str | Path | Mapping[str, Any] | Scenario, *, runner: RunFn | None = None
) -> ScenarioResult:
    """Run a scenario and raise AssertionError with the expected-vs-measured table on failure."""
    res = run_scenario(source, runner=runner)
    if not res.passed:
        raise AssertionError(res.report())
    return res
