"""Scenario TOML loading (cnc_emu.scenario) and expectation evaluation (cnc_emu.expectations)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cnc_emu.config import load_machine, with_overrides
from cnc_emu.errors import ConfigError
from cnc_emu.expectations import evaluate, evaluate_outcome
from cnc_emu.scenario import Op, OutcomeExpectation, RunStatus, load_scenario

BASE = {"program": "p.ngc", "machine": "paper-star", "planners": ["tfss"]}


def _load(extra: dict, tmp_path: Path):
    return load_scenario({**BASE, **extra}, base_dir=tmp_path)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_file_defaults_and_relative_paths(tmp_path: Path) -> None:
    (tmp_path / "m.toml").write_text("", encoding="utf-8")
    p = _write(
        tmp_path,
        'program = "sub/star.ngc"\nmachine = "m.toml"\nplanners = "scd"\n',
    )
    sc = load_scenario(p)
    assert sc.name == "s"
    assert sc.program == tmp_path / "sub" / "star.ngc"
    assert sc.machine == str(tmp_path / "m.toml")
    assert sc.planners == ("scd",)
    assert sc.mappers == ("exact",)
    assert sc.link == "none" and sc.inject is None and sc.outcome is None


def test_preset_machine_is_kept_by_name(tmp_path: Path) -> None:
    assert _load({}, tmp_path).machine == "paper-star"


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ({"planer": "tfss"}, "planer"),
        ({"expect": [{"key": "x", "le": 1, "lt": 2}]}, "expect[0].lt"),
        ({"expect": [{"key": "x", "le": 1}, {"key": "y", "ge": 1, "bogus": 1}]}, "expect[1].bogus"),
        ({"outcome": {"status": "fault", "latency": 3}}, "outcome.latency"),
    ],
)
def test_unknown_keys_name_key_and_file(tmp_path: Path, extra: dict, key: str) -> None:
    with pytest.raises(ConfigError) as ei:
        _load({**extra, "link": "virtual"}, tmp_path)
    assert ei.value.key == key
    assert ei.value.file == "<memory>"
    assert key in str(ei.value)


def test_unknown_key_in_file_names_the_file(tmp_path: Path) -> None:
    p = _write(tmp_path, 'program = "a.ngc"\nplanners = ["tfss"]\n[[expect]]\nkey = "k"\nlte = 1\n')
    with pytest.raises(ConfigError, match=r"s\.toml: expect\[0\]\.lte: unknown key"):
        load_scenario(p)


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        ({"expect": [{"key": "k"}]}, "exactly one of"),
        ({"expect": [{"key": "k", "le": 1, "ge": 0}]}, "exactly one of"),
        ({"expect": [{"key": "k", "between": [1]}]}, "low, high"),
        ({"expect": [{"key": "k", "le": "axes.q.max_jerk"}]}, "unknown machine reference"),
        ({"expect": [{"key": "k", "le": "machine.max_speed"}]}, "unknown machine reference"),
        ({"expect": [{"key": "k", "le": "fast"}]}, "only with eq"),
        ({"expect": [{"key": "k", "le": 1, "tol": 0.1}]}, "tol only with eq"),
        ({"inject": "drop=0.1"}, "needs a link"),
        ({"outcome": {"status": "broken"}}, "completed, fault"),
        ({"outcome": {"status": "completed", "within_periods": 3}}, "status = 'fault'"),
        ({"outcome": {"status": "fault"}}, "needs a link"),
        ({"overrides": {"machine.max_feed": "fast"}}, "expected a number"),
        ({"planners": []}, "non-empty list"),
    ],
)
def test_invalid_scenarios(tmp_path: Path, extra: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        _load(extra, tmp_path)


def test_missing_program(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as ei:
        load_scenario({"planners": ["tfss"]}, base_dir=tmp_path)
    assert ei.value.key == "program"


def test_machine_references_resolve_after_overrides(tmp_path: Path) -> None:
    sc = _load(
        {
            "expect": [
                {"key": "max_axis_jerk", "le": "1.05 * axes.*.max_jerk"},
                {"key": "max_chord_error_mm", "le": "machine.chord_tolerance"},
                {"key": "a", "between": ["0.5*axes.x.max_accel", "axes.x.max_accel * 2"]},
            ]
        },
        tmp_path,
    )
    m = with_overrides(load_machine("paper-star"), {"axes.y.max_jerk": 1000.0})
    jerk, chord, accel = sc.expectations
    assert jerk.op is Op.LE and jerk.bounds[0].factor == 1.05
    assert jerk.bounds[0].resolve(m) == pytest.approx({"x": 52500.0, "y": 1050.0, "z": 52500.0})
    assert chord.bounds[0].resolve(m) == pytest.approx(1e-4)
    assert [b.resolve(m) for b in accel.bounds] == pytest.approx([1250.0, 5000.0])


def test_evaluate_scalar_ops() -> None:
    m = load_machine("paper-star")
    sc = load_scenario(
        {
            **BASE,
            "expect": [
                {"key": "max_chord_error_mm", "le": "machine.chord_tolerance"},
                {"key": "setpoints", "ge": 100},
                {"key": "frames_lost", "eq": 0},
                {"key": "machining_time_s", "eq": 2.0, "tol": 0.01},
                {"key": "machining_time_s", "between": [1.0, 1.5]},
                {"key": "planner", "eq": "tfss"},
                {"key": "not_there", "le": 1},
            ],
        }
    )
    summary = {
        "max_chord_error_mm": 0.99e-4,
        "setpoints": 99,
        "frames_lost": 0,
        "machining_time_s": 2.005,
        "planner": "tfss",
    }
    got = [evaluate(e, summary, m).passed for e in sc.expectations]
    assert got == [True, False, True, True, False, True, False]
    missing = evaluate(sc.expectations[-1], summary, m)
    assert "missing" in missing.measured and "setpoints" in missing.measured
    assert "= 0.0001" in evaluate(sc.expectations[0], summary, m).expected


def test_evaluate_boundary_is_inclusive_and_nan_fails() -> None:
    m = load_machine("paper-star")
    (e,) = load_scenario({**BASE, "expect": [{"key": "k", "le": 1.0}]}).expectations
    assert evaluate(e, {"k": 1.0}, m).passed
    assert not evaluate(e, {"k": 1.0 + 1e-12}, m).passed
    assert not evaluate(e, {"k": float("nan")}, m).passed
    assert not evaluate(e, {"k": None}, m).passed


def test_evaluate_per_axis_values() -> None:
    m = with_overrides(load_machine("paper-star"), {"axes.z.max_accel": 100.0})
    (e,) = load_scenario(
        {**BASE, "expect": [{"key": "max_axis_accel", "le": "1.02 * axes.*.max_accel"}]}
    ).expectations
    assert evaluate(e, {"max_axis_accel": [2550.0, 2000.0, 102.0]}, m).passed
    assert not evaluate(e, {"max_axis_accel": [2550.0, 2000.0, 102.1]}, m).passed
    assert evaluate(e, {"max_axis_accel": {"x": 2550.0, "z": 50.0}}, m).passed
    # a scalar against per-axis bounds is held to the strictest axis
    assert evaluate(e, {"max_axis_accel": 102.0}, m).passed
    assert not evaluate(e, {"max_axis_accel": 103.0}, m).passed


def test_expectation_filters(tmp_path: Path) -> None:
    sc = _load(
        {"planners": ["tfss", "scd"], "expect": [{"key": "k", "le": 1, "planners": ["tfss"]}]},
        tmp_path,
    )
    (e,) = sc.expectations
    assert e.applies("tfss", "exact") and not e.applies("scd", "exact")


def test_outcome_clean_and_fault() -> None:
    fault = {"kind": "following_error", "node": 2, "latency_periods": 2.0, "message": "FE"}
    # no outcome table: a clean finish is expected
    assert [o.passed for o in evaluate_outcome(None, None)] == [True]
    assert [o.passed for o in evaluate_outcome(None, fault)] == [False]
    exp = OutcomeExpectation(RunStatus.FAULT, "FOLLOWING-ERROR", 2, 3)
    assert all(o.passed for o in evaluate_outcome(exp, fault))
    late = {**fault, "latency_periods": 3.5}
    assert [o.label for o in evaluate_outcome(exp, late) if not o.passed] == [
        "outcome.latency_periods"
    ]
    other = {**fault, "kind": "FaultKind.HEARTBEAT_TIMEOUT", "node": 1}
    bad = [o.label for o in evaluate_outcome(exp, other) if not o.passed]
    assert bad == ["outcome.fault", "outcome.node"]
    assert not all(o.passed for o in evaluate_outcome(exp, None))
    unknown_latency = {"kind": "following_error", "node": 2}
    assert not all(o.passed for o in evaluate_outcome(exp, unknown_latency))


def test_inject_is_validated_by_the_link_parser(tmp_path: Path) -> None:
    ok = _load({"link": "virtual", "inject": "fault_node=2@0.5s"}, tmp_path)
    assert ok.inject == "fault_node=2@0.5s"
    with pytest.raises(ConfigError) as ei:
        _load({"link": "virtual", "inject": "explode=1"}, tmp_path)
    assert ei.value.key == "inject" and "explode" in str(ei.value)
