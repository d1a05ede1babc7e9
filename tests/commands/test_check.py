"""`cnc-emu check`: exit codes, the table and the JUnit XML report (fake run function)."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import cnc_emu.testing
from cnc_emu.cli import main


@dataclasses.dataclass
class FakeRun:
    summary: dict
    fault: object = None


def fake_run(program, machine, **kw):
    return FakeRun({"max_chord_error_mm": 5e-5 if kw["planner"] == "tfss" else 2e-4})


@pytest.fixture
def scenario_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Path]:
    monkeypatch.setattr(cnc_emu.testing, "_default_runner", lambda: fake_run)
    (tmp_path / "p.ngc").write_text("G1 X1 F100\n", encoding="utf-8")
    body = 'program = "p.ngc"\nmachine = "paper-star"\nplanners = [{}]\n'
    body += '[[expect]]\nkey = "max_chord_error_mm"\nle = "machine.chord_tolerance"\n'
    good = tmp_path / "good.toml"
    good.write_text(body.format('"tfss"'), encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(body.format('"tfss", "scd"'), encoding="utf-8")
    return good, bad


def test_exit_codes(scenario_files, capsys) -> None:
    good, bad = scenario_files
    assert main(["check", str(good)]) == 0
    out = capsys.readouterr().out
    assert "max_chord_error_mm" in out and "PASS" in out and "1/1" in out
    assert main(["check", str(good), str(bad)]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "0.0002" in out and "1/2" in out
    assert main(["check", "--quiet", str(good), str(bad)]) == 1
    out = capsys.readouterr().out
    assert "PASS good: 2 checks" in out
    assert "scd/exact" in out and "tfss/exact" not in out  # only the failing rows of bad


def test_invalid_scenario_exits_2(tmp_path: Path, capsys) -> None:
    p = tmp_path / "x.toml"
    p.write_text('program = "p.ngc"\nplanners = ["tfss"]\nspeed = 3\n', encoding="utf-8")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert "x.toml" in err and "speed" in err and "unknown key" in err


def test_junit_report(scenario_files, tmp_path: Path) -> None:
    good, bad = scenario_files
    report = tmp_path / "r.xml"
    assert main(["check", str(good), str(bad), "--junit", str(report)]) == 1
    root = ET.parse(report).getroot()
    assert root.tag == "testsuites"
    assert root.get("tests") == "6" and root.get("failures") == "1"
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == ["good", "bad"]
    failing = [tc for tc in root.iter("testcase") if tc.find("failure") is not None]
    assert len(failing) == 1
    assert failing[0].get("classname") == "bad.scd.exact"
    assert "measured 0.0002" in failing[0].find("failure").get("message")
