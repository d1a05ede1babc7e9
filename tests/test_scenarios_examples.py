"""Every example scenario in scenarios/ on the real pipeline, and that they cover the samples."""

from __future__ import annotations

import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cnc_emu.cli import main
from cnc_emu.testing import assert_scenario, run_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def test_every_sample_has_a_scenario() -> None:
    used = {
        (ROOT / "scenarios" / tomllib.loads(p.read_text(encoding="utf-8"))["program"]).resolve()
        for p in SCENARIOS
    }
    samples = {p.resolve() for p in (ROOT / "gcode_samples").glob("*.ngc")}
    assert samples, "no samples found"
    assert samples <= used, f"samples without a scenario: {sorted(samples - used)}"


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_example_scenario(path: Path) -> None:
    res = assert_scenario(path)
    assert all(c.outcomes for c in res.cases)
    if res.scenario.link == "none":
        assert all(len(c.setpoints.t) == c.summary["setpoints"] for c in res.cases)


def test_a_tightened_bound_fails_on_the_real_pipeline() -> None:
    data = tomllib.loads((ROOT / "scenarios" / "fault_silence.toml").read_text(encoding="utf-8"))
    data["outcome"]["within_periods"] = 0  # measured latency is one period
    res = run_scenario(data, base_dir=ROOT / "scenarios")
    (bad,) = res.case("tfss").failures
    assert bad.label == "outcome.latency_periods"
    assert res.case("tfss").fault["kind"] == "bus_silent"


def test_check_cli_junit_on_a_real_scenario(tmp_path: Path) -> None:
    report = tmp_path / "junit.xml"
    code = main(["check", str(ROOT / "scenarios" / "fault_silence.toml"), "--junit", str(report)])
    assert code == 0
    root = ET.parse(report).getroot()
    assert root.get("failures") == "0" and int(root.get("tests")) == 3
