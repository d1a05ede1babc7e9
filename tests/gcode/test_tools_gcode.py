"""Tool table: the tool.tbl reader, its units, where it comes from, and G43 without one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cnc_emu.config import ConfigError, load_machine, with_tool_table
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import ToolTable, parse_string

TABLE = "T1 P1 Z10 D6 ;six mm end mill\n\n; a comment line\nT7 P3 X1.5 Z-2.5 D3 I10 J20 Q2\n"


def _z_after_g43(text: str, **kw: object) -> float:
    prog = parse_string(text, **kw)  # type: ignore[arg-type]
    return prog.motions[-1].end[2]


def test_table_is_read_in_mm_or_inch() -> None:
    mm = ToolTable.parse(TABLE, "t.tbl", "mm")
    assert mm.get(1).xyz == (0.0, 0.0, 10.0) and mm.get(1).diameter == 6.0
    t7 = mm.get(7)
    assert (t7.pocket, t7.xyz, t7.front_angle, t7.back_angle, t7.orientation) == (
        3,
        (1.5, 0.0, -2.5),
        10.0,
        20.0,
        2,
    )
    inch = ToolTable.parse(TABLE, "t.tbl", "inch")
    assert inch.get(1).xyz[2] == pytest.approx(254.0)
    assert inch.get(7).front_angle == 10.0  # angles are not lengths
    assert mm.get(0) is not None and mm.get(2) is None


@pytest.mark.parametrize(
    ("text", "line", "col", "msg"),
    [
        ("T1 P1 Z1\nT2 P2 K4\n", 2, 7, "Unknown tool table word 'K4'"),
        ("T1 P1 Zx\n", 1, 7, "Bad number"),
        ("T1 P1 Z1 Z2\n", 1, 10, "Two Z words"),
        ("P1 Z1\n", 1, 1, "without a T word"),
        ("T1.5 Z1\n", 1, 1, "must be an integer"),
        ("T1 Z1\nT1 Z2\n", 2, 1, "appears twice"),
    ],
)
def test_bad_table_names_file_line_col(text: str, line: int, col: int, msg: str) -> None:
    with pytest.raises(GcodeError) as info:
        ToolTable.parse(text, "bad.tbl")
    err = info.value
    assert (err.file, err.line, err.col) == ("bad.tbl", line, col) and msg in err.message


def test_g43_needs_a_table_and_a_known_tool() -> None:
    # no table: T and M6 take any number, but G43 of a real tool is LinuxCNC's error
    with pytest.raises(GcodeError) as info:
        parse_string("G21 T1 M6\nG43 H1\nG0 Z5\n", "p.ngc")
    assert (info.value.line, info.value.col) == (2, 5)
    assert info.value.message == "Requested tool 1 not found in the tool table"
    with pytest.raises(GcodeError, match="Requested tool 1 not found"):
        parse_string("G21 T1 M6\nG43\nG0 Z5\n")
    assert _z_after_g43("G21 G43 H0\nG0 Z5\n") == 5.0  # tool 0 (none loaded): no offset
    table = ToolTable.parse(TABLE)
    assert _z_after_g43("G21 T1 M6\nG43\nG0 Z5\n", tool_table=table) == 15.0
    with pytest.raises(GcodeError, match="Requested tool 2 not found"):
        parse_string("G21 T2\n", tool_table=table)
    # nothing moves in a rejected program: parse_string returns no Program at all


def test_g10_l1_writes_a_copy_of_the_table() -> None:
    table = ToolTable.parse(TABLE)
    z = _z_after_g43("G21 G10 L1 P1 Z4\nT1 M6 G43\nG0 Z5\n", tool_table=table)
    assert z == 9.0 and table.get(1).xyz[2] == 10.0  # the caller's table is untouched


def test_machine_toml_table_relative_to_the_toml(tmp_path: Path) -> None:
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "shop.tbl").write_text("T3 P3 Z1\n")
    text = (
        Path(__file__).resolve().parents[2] / "cnc_emu" / "presets" / "default.toml"
    ).read_text()
    text = text.replace(
        "[machine]\n", '[machine]\ntool_table = "tools/shop.tbl"\ntool_table_units = "inch"\n', 1
    )
    toml = tmp_path / "m.toml"
    toml.write_text(text)
    m = load_machine(toml)
    assert m.tool_table == str(tmp_path / "tools" / "shop.tbl")
    assert _z_after_g43("G21 T3 M6 G43 H3\nG0 X1 Z5\n", machine=m) == pytest.approx(30.4)
    m2 = with_tool_table(m, None, "mm")
    assert _z_after_g43("G21 T3 M6 G43 H3\nG0 X1 Z5\n", machine=m2) == pytest.approx(6.0)
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('tool_table_units = "inch"', 'tool_table_units = "cm"'))
    with pytest.raises(ConfigError, match="tool_table_units"):
        load_machine(bad)
    with pytest.raises(ConfigError, match="no such tool table"):
        with_tool_table(m, tmp_path / "missing.tbl")


def test_parse_command_takes_tool_table_options(tmp_path: Path) -> None:
    (tmp_path / "t.tbl").write_text("T5 P5 Z0.5\n")
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 T5 M6\nG43 H5\nG0 X1 Z5\nM2\n")
    cmd = [
        sys.executable,
        "-m",
        "cnc_emu",
        "parse",
        str(prog),
        "--tool-table",
        str(tmp_path / "t.tbl"),
    ]
    out = subprocess.run(cmd + ["--tool-table-units", "inch"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    rapid = [json.loads(ln) for ln in out.stdout.splitlines() if '"rapid"' in ln][-1]
    assert rapid["end"][2] == pytest.approx(5 + 12.7)
    out = subprocess.run(cmd[:-2], capture_output=True, text=True)
    assert out.returncode == 2 and "p.ngc:2:5: Requested tool 5 not found" in out.stderr


@pytest.mark.parametrize(
    "argv",
    [
        ["parse", "p.ngc"],
        ["plan", "p.ngc"],
        ["run", "p.ngc"],
        ["compare", "p.ngc"],
        ["tui", "p.ngc"],
        ["check", "s.toml"],
        ["sweep", "p.ngc", "--out", "o.csv"],
    ],
)
def test_every_command_takes_the_tool_table_options(argv: list[str]) -> None:
    from cnc_emu.cli import build_parser

    args = build_parser().parse_args([*argv, "--tool-table", "t.tbl", "--tool-table-units", "inch"])
    assert (args.tool_table, args.tool_table_units) == ("t.tbl", "inch")


def test_sweep_cases_carry_the_tool_table(tmp_path: Path) -> None:
    from cnc_emu.commands.sweep import build_cases, run_case

    (tmp_path / "t.tbl").write_text("T5 P5 Z1\n")
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 T5 M6\nG43 H5\nG1 X1 Z1 F600\nM2\n")
    kw = {"link": "none", "tool_table": str(tmp_path / "t.tbl"), "tool_table_units": "mm"}
    (case,) = build_cases([str(prog)], ["tfss"], "default", **kw)
    assert case.tool_table == str(tmp_path / "t.tbl")
    assert run_case(case)["status"] == "ok"
    (bare,) = build_cases([str(prog)], ["tfss"], "default", link="none")
    row = run_case(bare)
    assert row["status"] == "error" and "Requested tool 5 not found" in row["error"]
