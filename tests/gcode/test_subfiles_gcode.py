"""Subroutine files: where ``o<name> call`` looks for name.ngc, and errors inside those files."""

from __future__ import annotations

from pathlib import Path

import pytest

from cnc_emu.config import load_machine
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import parse_file, parse_string

SUB = "o<{0}> sub\n  G1 X[#1] F100\no<{0}> endsub\n"


def test_program_directory_comes_before_the_path(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    (tmp_path / "twice.ngc").write_text(SUB.format("twice").replace("#1]", "#1 * 2]"))
    (tmp_path / "lib" / "twice.ngc").write_text(SUB.format("twice"))
    (tmp_path / "lib" / "once.ngc").write_text(SUB.format("once"))
    prog = tmp_path / "p.ngc"
    prog.write_text("G21\no<twice> call [3]\no<once> call [4]\nM2\n")
    ends = [m.end[0] for m in parse_file(prog, subroutine_path=[tmp_path / "lib"]).motions]
    assert ends == [6.0, 4.0]


def test_subroutine_path_from_the_machine_toml(tmp_path: Path) -> None:
    (tmp_path / "subs").mkdir()
    (tmp_path / "subs" / "mark.ngc").write_text(SUB.format("mark"))
    preset = Path(__file__).resolve().parents[2] / "cnc_emu" / "presets" / "default.toml"
    toml = tmp_path / "m.toml"
    toml.write_text(
        preset.read_text().replace("[machine]\n", '[machine]\nsubroutine_path = ["subs"]\n', 1)
    )
    machine = load_machine(toml)
    prog = parse_string("G21\no<mark> call [7]\n", "<text>", machine)
    assert prog.motions[-1].end[0] == 7.0


def test_missing_file_names_the_searched_directories(tmp_path: Path) -> None:
    prog = tmp_path / "p.ngc"
    prog.write_text("G21\nG0 X1\no<nowhere> call\nM2\n")
    with pytest.raises(GcodeError) as info:
        parse_file(prog, subroutine_path=[tmp_path / "lib"])
    err = info.value
    assert (err.file, err.line) == (str(prog), 3)
    assert "o<nowhere> not defined" in err.message and str(tmp_path) in err.message


def test_error_inside_a_file_names_that_file_and_line(tmp_path: Path) -> None:
    (tmp_path / "deep.ngc").write_text("o<deep> sub\n  G1 X1 F100\n  G1 X[1/0]\no<deep> endsub\n")
    (tmp_path / "outer.ngc").write_text("o<outer> sub\n  o<deep> call\no<outer> endsub\n")
    prog = tmp_path / "p.ngc"
    prog.write_text("G21\no<outer> call\nM2\n")
    with pytest.raises(GcodeError) as info:
        parse_file(prog)
    err = info.value
    assert (Path(err.file).name, err.line) == ("deep.ngc", 3)
    assert "zero" in err.message.lower()


def test_file_without_the_sub(tmp_path: Path) -> None:
    (tmp_path / "other.ngc").write_text(SUB.format("different"))
    prog = tmp_path / "p.ngc"
    prog.write_text("G21\no<other> call\nM2\n")
    with pytest.raises(GcodeError, match=r"other.ngc does not define o<other> sub"):
        parse_file(prog)
    # the main program never runs into an appended file's lines
    (tmp_path / "tail.ngc").write_text(SUB.format("tail") + "G0 X99\n")
    prog.write_text("G21\no<tail> call [2]\n")
    assert [m.end[0] for m in parse_file(prog).motions] == [2.0]
