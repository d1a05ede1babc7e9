"""`cnc-emu parse`: JSON lines on stdout, FILE:LINE:COL errors with exit 2, every sample parses."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from cnc_emu.commands import parse as parse_cmd
from cnc_emu.errors import CncEmuError

SAMPLES = Path(__file__).resolve().parents[2] / "gcode_samples"


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the parse command the way cli.main does (CncEmuError -> one stderr line, exit 2)."""
    parser = argparse.ArgumentParser(prog="cnc-emu")
    parse_cmd.register(parser.add_subparsers())
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except CncEmuError as exc:
        print(str(exc), file=__import__("sys").stderr)
        rc = 2
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_json_lines(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "p.ngc"
    f.write_text(
        "G21 G90 G17 G94\nG0 X1 Y2\nG1 X10 F600\nG3 X10 Y2 I-4.5 J0 P2 Z-1\n"
        "G6.2 K0\nK0 X20 Y20\nK0 X30 Y2\nK0 X40 Y2\nK1\nK1\nK1\nK1\nG4 P0.5\nM3 S100\nM2\n"
    )
    rc, out, err = run_cli(["parse", str(f)], capsys)
    assert rc == 0 and err == ""
    rows = [json.loads(line) for line in out.splitlines()]
    assert [r["kind"] for r in rows] == ["rapid", "line", "arc", "nurbs", "dwell", "spindle", "end"]
    rapid, line, arc, nurbs = rows[:4]
    assert rapid == {"line": 2, "kind": "rapid", "start": [0, 0, 0], "end": [1, 2, 0], "feed": None}
    assert line["feed"] == 10.0 and line["start"] == [1, 2, 0] and line["end"] == [10, 2, 0]
    assert arc["center"] == [5.5, 2, 0] and arc["normal"] == [0, 0, 1] and arc["turns"] == 2
    assert nurbs["degree"] == 3 and nurbs["knots"] == [0, 0, 0, 0, 1, 1, 1, 1]
    assert nurbs["points"][0] == [10, 2, -1] and nurbs["weights"] == [1, 1, 1, 1]
    assert rows[4]["seconds"] == 0.5 and rows[5]["state"] == "cw"


def test_error_is_file_line_col(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "bad.ngc"
    f.write_text("G21\nG0 X1\nG1 X2\n")
    rc, out, err = run_cli(["parse", str(f)], capsys)
    assert rc == 2 and out == ""
    assert err.strip() == f"{f}:3:1: Cannot do G1 with zero feed rate"


def test_machine_soft_limits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "far.ngc"
    f.write_text("G21 G90\nG0 X200\n")
    rc, _, err = run_cli(["parse", str(f), "--machine", "default"], capsys)
    assert rc == 2 and "2:4: Rapid move on line 2 would exceed X's positive limit" in err
    rc, _, _ = run_cli(["parse", str(f), "--machine", "paper-star"], capsys)
    assert rc == 0


SAMPLE_FILES = sorted(SAMPLES.glob("*.ngc"))


@pytest.mark.parametrize("sample", SAMPLE_FILES, ids=[p.name for p in SAMPLE_FILES])
def test_every_sample_parses(sample: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run_cli(["parse", str(sample)], capsys)
    assert rc == 0 and err == ""
    rows = [json.loads(line) for line in out.splitlines()]
    assert rows[-1]["kind"] == "end"
    assert any(r["kind"] == "nurbs" for r in rows)
    text = sample.read_text().splitlines()
    assert any(line.startswith("G21 G90 G17 G94") for line in text[:6])
