"""cnc_emu.testing with a fake run function (the real pipeline is covered by the scenario tests)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from cnc_emu.errors import DriveFaultError, GcodeError
from cnc_emu.testing import assert_scenario, fault_info, run_scenario


@dataclasses.dataclass
class FakeRun:
    summary: dict
    setpoints: Any = None
    events: tuple = ()
    fault: Any = None


class FakeRunner:
    """Records its calls; the summary depends on the planner and the machine."""

    def __init__(self, fault: Any = None, raises: Exception | None = None) -> None:
        self.calls: list[dict] = []
        self.fault = fault
        self.raises = raises

    def __call__(self, program: str, machine, **kw) -> FakeRun:
        self.calls.append({"program": program, "machine": machine, **kw})
        if self.raises:
            raise self.raises
        jerk = machine.max_jerk * (1.01 if kw["planner"] == "tfss" else 1.2)
        return FakeRun(
            summary={"planner": kw["planner"], "max_axis_jerk": jerk, "setpoints": 3},
            setpoints=[[0.0, 0.0], [1.0, 1.0]],
            fault=self.fault,
        )


def _scenario(tmp_path: Path, **extra) -> dict:
    prog = tmp_path / "p.ngc"
    prog.write_text("G1 X1 F100\nM2\n", encoding="utf-8")
    return {
        "program": str(prog),
        "machine": "paper-star",
        "planners": ["tfss", "scd"],
        "mappers": ["exact", "fcp"],
        "overrides": {"machine.max_jerk": 1000.0},
        "expect": [{"key": "max_axis_jerk", "le": "1.05 * machine.max_jerk"}],
        **extra,
    }


def test_cases_cover_planner_x_mapper(tmp_path: Path) -> None:
    runner = FakeRunner()
    res = run_scenario(_scenario(tmp_path), runner=runner)
    assert [(c.planner, c.mapper) for c in res.cases] == [
        ("tfss", "exact"),
        ("tfss", "fcp"),
        ("scd", "exact"),
        ("scd", "fcp"),
    ]
    assert all(c["machine"].max_jerk == 1000.0 for c in runner.calls)  # overrides applied
    assert all(c["link"] == "none" and "inject" not in c for c in runner.calls)
    assert res.case("tfss").passed and res.case("tfss", "fcp").passed
    assert not res.case("scd").passed
    assert not res.passed
    assert res.case("tfss").setpoints == [[0.0, 0.0], [1.0, 1.0]]
    assert res.case("tfss").summary["planner"] == "tfss"
    with pytest.raises(KeyError):
        res.case("cte")


def test_assert_scenario_reports_table(tmp_path: Path) -> None:
    with pytest.raises(AssertionError) as ei:
        assert_scenario(_scenario(tmp_path), runner=FakeRunner())
    text = str(ei.value)
    assert "scd/exact: FAIL max_axis_jerk ≤ 1.05·machine.max_jerk = 1050" in text
    assert "measured 1200" in text
    ok = _scenario(tmp_path, planners=["tfss"])
    assert assert_scenario(ok, runner=FakeRunner()).passed


def test_unexpected_fault_fails(tmp_path: Path) -> None:
    fault = {"kind": "following_error", "node": 2, "latency_periods": 1}
    res = run_scenario(_scenario(tmp_path, planners=["tfss"]), runner=FakeRunner(fault=fault))
    (bad,) = res.case("tfss").failures
    assert bad.label == "outcome.status" and "following_error" in bad.measured


def test_expected_fault_passes_and_inject_is_passed(tmp_path: Path) -> None:
    @dataclasses.dataclass
    class Fault:
        kind: Any
        node: int
        detected_period: int
        injected_period: int

    import enum

    class Kind(enum.Enum):
        FOLLOWING_ERROR = 1

    runner = FakeRunner(fault=Fault(Kind.FOLLOWING_ERROR, 2, 1502, 1500))
    sc = _scenario(
        tmp_path,
        planners=["tfss"],
        mappers=["exact"],
        link="virtual",
        inject="fault_node=2@1.5s",
        outcome={"status": "fault", "fault": "following_error", "node": 2, "within_periods": 3},
    )
    res = run_scenario(sc, runner=runner)
    assert runner.calls[0]["inject"] == "fault_node=2@1.5s"
    assert runner.calls[0]["link"] == "virtual"
    assert res.passed, res.report()
    assert res.case("tfss").fault["latency_periods"] == 2.0
    sc["outcome"]["within_periods"] = 1
    assert not run_scenario(sc, runner=runner).passed


def test_raised_errors(tmp_path: Path) -> None:
    res = run_scenario(
        _scenario(tmp_path, planners=["tfss"], mappers=["exact"]),
        runner=FakeRunner(raises=GcodeError("bad", file="p.ngc", line=1, col=1)),
    )
    c = res.case("tfss")
    assert not c.passed and "GcodeError" in c.error and "p.ngc:1:1" in c.error
    # a drive fault raised as an exception counts as the fault when one is expected
    sc = _scenario(
        tmp_path,
        planners=["tfss"],
        mappers=["exact"],
        link="virtual",
        outcome={"status": "fault", "fault": "DriveFaultError"},
    )
    res = run_scenario(sc, runner=FakeRunner(raises=DriveFaultError("node 2 following error")))
    assert res.passed, res.report()


def test_fault_info_normalizes() -> None:
    assert fault_info(None, 0.001) is None
    info = fault_info({"kind": "lost_tpdo", "detected_t": 1.503, "injected_t": 1.5}, 0.001)
    assert info["kind"] == "lost_tpdo"
    assert info["latency_periods"] == pytest.approx(3.0)
    assert fault_info(DriveFaultError("x"), 0.001) == {"kind": "DriveFaultError", "message": "x"}


def test_missing_program_is_config_error(tmp_path: Path) -> None:
    from cnc_emu.errors import ConfigError

    sc = _scenario(tmp_path)
    sc["program"] = str(tmp_path / "nope.ngc")
    with pytest.raises(ConfigError, match="no such program"):
        run_scenario(sc, runner=FakeRunner())


def test_crash_is_a_case_error_with_traceback(tmp_path: Path) -> None:
    res = run_scenario(
        _scenario(tmp_path, planners=["tfss"], mappers=["exact"]),
        runner=FakeRunner(raises=ZeroDivisionError("oops")),
    )
    c = res.case("tfss")
    assert not c.passed and c.error == "ZeroDivisionError: oops"
    assert "Traceback" in c.traceback and "ZeroDivisionError" in res.report()


def test_event_counts_are_expectation_keys(tmp_path: Path) -> None:
    from cnc_emu.gcode.program import Event, EventKind

    @dataclasses.dataclass
    class Rec:
        t: float
        s: float
        event: Event

    events = (
        Rec(0.0, 0.0, Event(1, EventKind.TOOL)),
        Rec(1.0, 5.0, Event(9, EventKind.PROGRAM_END)),
    )

    class Runner(FakeRunner):
        def __call__(self, program, machine, **kw):
            run = super().__call__(program, machine, **kw)
            run.events = events
            return run

    sc = _scenario(
        tmp_path,
        planners=["tfss"],
        mappers=["exact"],
        expect=[
            {"key": "events.end", "eq": 1},
            {"key": "events.tool", "eq": 1},
            {"key": "events.pause", "eq": 0},
            {"key": "events.spindle", "ge": 1},
        ],
    )
    res = run_scenario(sc, runner=Runner())
    assert [o.passed for o in res.case("tfss").outcomes] == [True, True, True, False, True]
    assert "events.end" not in res.case("tfss").summary  # the summary stays the run's own


def test_machine_and_override_errors_name_the_scenario(tmp_path: Path) -> None:
    from cnc_emu.errors import ConfigError

    sc = _scenario(tmp_path, overrides={"axes.x.max_speed": 1.0})
    with pytest.raises(ConfigError) as ei:
        run_scenario(sc, runner=FakeRunner())
    assert ei.value.key == "overrides.axes.x.max_speed" and ei.value.file == "<memory>"
    sc = _scenario(tmp_path, overrides={"machine.max_feed": -1.0})
    with pytest.raises(ConfigError, match="overrides.machine.max_feed: must be positive"):
        run_scenario(sc, runner=FakeRunner())
    sc = _scenario(tmp_path, machine="no-such-mill.toml")
    with pytest.raises(ConfigError) as ei:
        run_scenario(sc, runner=FakeRunner())
    assert ei.value.key == "machine" and "no-such-mill.toml" in str(ei.value)
