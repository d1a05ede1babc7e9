"""`cnc-emu run` and `cnc-emu compare`: the outputs of docs/contracts.md, exit codes, the plot."""

import json

import numpy as np
import pytest

from cnc_emu.cli import main
from cnc_emu.telemetry.outputs import read_setpoints_csv
from cnc_emu.telemetry.runinfo import LINK_KEYS, SUMMARY_KEYS

PROGRAM = """G21 G90 G17 G64
G0 X0 Y0 Z0
G1 X20 Y0 F3000
G3 X30 Y10 I0 J10
G6.2 P4 K0 X30 Y10 Z0 R1 F3000
K0 X30 Y20 Z0 R1
K0 X40 Y30 Z0 R2
K0 X50 Y10 Z0 R1
K0.5 X60 Y20 Z0 R1
K1
K1
K1
K1
G1 X60 Y30
M2
"""


@pytest.fixture
def program(tmp_path):
    f = tmp_path / "part.ngc"
    f.write_text(PROGRAM)
    return f


def test_run_writes_the_contract(program, tmp_path, capsys):
    csv, js = tmp_path / "sp.csv", tmp_path / "sum.json"
    rc = main(
        [
            "run",
            str(program),
            "--planner",
            "tfss",
            "--machine",
            "paper-star",
            "--link",
            "none",
            "--setpoints",
            str(csv),
            "--summary-json",
            str(js),
        ]
    )
    assert rc == 0
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "x", "y", "z", "s", "feed"]
    assert header[6:] == ["u", "segment"]
    row = csv.read_text().splitlines()[5].split(",")
    for cell in row[1:5]:
        assert len(cell.split(".")[1]) == 9  # 9 decimals for positions and s
    summary = json.loads(js.read_text())
    assert list(summary)[: len(SUMMARY_KEYS)] == list(SUMMARY_KEYS)
    assert summary["planner"] == "tfss" and summary["mapper"] == "exact"
    assert not set(LINK_KEYS) - {"link"} & set(summary)
    cols = read_setpoints_csv(csv)
    assert len(cols["t"]) == summary["setpoints"]
    np.testing.assert_allclose([cols["x"][-1], cols["y"][-1]], [60, 30], atol=1e-9)
    out = capsys.readouterr().out
    assert "machining time" in out and "chord error" in out


def test_run_with_drives_adds_link_keys(program, tmp_path):
    csv, js = tmp_path / "sp.csv", tmp_path / "sum.json"
    rc = main(
        [
            "run",
            str(program),
            "--machine",
            "paper-star",
            "--link",
            "virtual",
            "--quiet",
            "--setpoints",
            str(csv),
            "--summary-json",
            str(js),
        ]
    )
    assert rc == 0
    summary = json.loads(js.read_text())
    assert set(LINK_KEYS) <= set(summary)
    assert summary["frames_lost"] == 0 and summary["link"] == "virtual"
    assert csv.read_text().splitlines()[0].endswith("x_act,y_act,z_act")


def test_run_fault_exits_non_zero_and_keeps_outputs(program, tmp_path, capsys):
    csv, js, log = tmp_path / "sp.csv", tmp_path / "sum.json", tmp_path / "run.csv"
    rc = main(
        [
            "run",
            str(program),
            "--machine",
            "paper-star",
            "--link",
            "virtual",
            "--quiet",
            "--inject",
            "fault_node=1@0.2s",
            "--setpoints",
            str(csv),
            "--summary-json",
            str(js),
            "--log",
            str(log),
        ]
    )
    assert rc != 0
    err = capsys.readouterr().err
    assert "fault" in err.lower()
    summary = json.loads(js.read_text())
    assert summary["state"] == "fault"
    assert log.exists() and csv.exists()


def test_run_unknown_mapper_is_a_clear_error(program, capsys):
    rc = main(
        ["run", str(program), "--machine", "paper-star", "--link", "none", "--mapper", "nope"]
    )
    assert rc == 2
    assert "known" in capsys.readouterr().err


def test_compare_json_and_plot(program, tmp_path, capsys):
    png = tmp_path / "cmp.png"
    rc = main(
        [
            "compare",
            str(program),
            "--planners",
            "tfss,cte",
            "--machine",
            "paper-star",
            "--link",
            "none",
            "--plot",
            str(png),
            "--json",
        ]
    )
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= {"tfss", "cte", "program", "machine"}
    for name in ("tfss", "cte"):
        assert set(SUMMARY_KEYS) <= set(data[name])
    # the paper's ordering: CTE is faster but breaks the jerk limit
    assert data["cte"]["machining_time_s"] < data["tfss"]["machining_time_s"]
    assert data["cte"]["max_axis_jerk"] > data["tfss"]["max_axis_jerk"]
    assert png.stat().st_size > 20_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_compare_table(program, capsys):
    rc = main(
        [
            "compare",
            str(program),
            "--planners",
            "tfss,scd",
            "--machine",
            "paper-star",
            "--link",
            "none",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    for label in (
        "planning time",
        "machining time",
        "max chord error",
        "max axis jerk",
        "max feed fluctuation",
        "tfss",
        "scd",
    ):
        assert label in out


def test_compare_warns_about_broken_limits(program, capsys):
    rc = main(
        ["compare", str(program), "--planners", "tfss,cte", "--machine", "paper-star"]
        + ["--link", "none"]
    )
    assert rc == 0
    cap = capsys.readouterr()
    assert "limit violations" in cap.out and "worst limit ratio" in cap.out
    assert "cte: limit broken: axis_jerk" in cap.err
    assert "tfss: limit broken" not in cap.err


def test_run_strict_limits_is_a_controlled_stop(program, tmp_path, capsys):
    out = tmp_path / "s.json"
    args = ["run", str(program), "--machine", "paper-star", "--link", "none", "--planner", "cte"]
    assert main(args + ["--summary-json", str(out), "--quiet"]) == 0  # warned, not stopped
    assert "limit broken" in capsys.readouterr().err
    assert json.loads(out.read_text())["state"] == "done"
    rc = main(args + ["--summary-json", str(out), "--quiet", "--strict-limits"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "limit_violation" in err and "stopped in" in err
    summary = json.loads(out.read_text())
    assert summary["state"] == "fault" and summary["fault"] == "limit_violation"
    assert summary["limit_violations"] >= 1
