"""Modal state: groups, motion continuation, units, feed modes, path control, events."""

from __future__ import annotations

import math

import pytest

from cnc_emu.errors import GcodeError
from cnc_emu.gcode import Dwell, Event, EventKind, LineMove, PathMode, RapidMove, parse_string


def err(text: str) -> GcodeError:
    with pytest.raises(GcodeError) as info:
        parse_string(text)
    return info.value


@pytest.mark.parametrize(
    ("text", "message", "col"),
    [
        ("G0 G1 X1", "Two g codes used from same modal group", 4),
        ("G17 G18", "Two g codes used from same modal group", 5),
        ("G90 G91", "Two g codes used from same modal group", 5),
        ("G20 G21", "Two g codes used from same modal group", 5),
        ("G54 G55", "Two g codes used from same modal group", 5),
        ("M3 M4", "Two m codes used from same modal group", 4),
        ("M7 M9", "Two m codes used from same modal group", 4),
        ("G12 X1", "Unknown g code used", 1),
        ("M123", "Unknown m code used", 1),
        ("G1 X1 X2 F10", "Multiple X words on one line", 7),
        ("X1", "Cannot use axis values without a g code that uses them", 1),
        ("G80 X1", "Cannot use axis values with G80", 5),
        ("G0 G92 X1", "Cannot use two g codes that both use axis values", 1),
        ("G1 X1", "Cannot do G1 with zero feed rate", 1),
        ("G1 X1 F-5", "Negative f word used", 7),
        ("G4", "Dwell time missing with G4", 1),
        ("G92", "All axes missing with G52 or G92", 1),
        ("S-1", "Negative spindle speed used", 1),
        ("G33 X1 K1", "G33 is not supported by this interpreter", 1),
        ("G0 A1", "Axis A is not supported (only X, Y, Z)", 4),
    ],
)
def test_block_errors(text: str, message: str, col: int) -> None:
    e = err("G21\n" + text + "\n")
    assert e.message == message
    assert (e.line, e.col) == (2, col)


def test_motion_words_continue_the_active_mode() -> None:
    prog = parse_string("G1 X1 F60\nY2\nZ3\nG0 X0\nY0\n")
    kinds = [type(m) for m in prog.motions]
    assert kinds == [LineMove, LineMove, LineMove, RapidMove, RapidMove]
    assert prog.motions[2].end == (1.0, 2.0, 3.0)
    assert prog.motions[0].feed == pytest.approx(1.0)  # F60 mm/min = 1 mm/s


def test_incremental_and_absolute() -> None:
    prog = parse_string("G91 G0 X1 Y1\nX1\nG90 X5\n")
    assert [m.end for m in prog.motions] == [(1, 1, 0), (2, 1, 0), (5, 1, 0)]


def test_inch_units_convert_positions_and_feed() -> None:
    prog = parse_string("G20 G1 X1 Y-0.5 F10\nG21 G1 X10\n")
    a, b = prog.motions
    assert a.end == pytest.approx((25.4, -12.7, 0.0))
    assert a.feed == pytest.approx(10 * 25.4 / 60.0)
    assert b.end == pytest.approx((10.0, -12.7, 0.0))
    assert b.feed == pytest.approx(10 / 60.0)  # the F number stays, now read in mm/min


def test_inverse_time_feed_uses_the_move_length() -> None:
    prog = parse_string("G93 G1 X30 Y40 F2\nG1 X0 Y40 F0.5\n")
    a, b = prog.motions
    assert a.feed == pytest.approx(50.0 * 2.0 / 60.0)  # 50 mm in 1/2 min
    assert b.feed == pytest.approx(30.0 * 0.5 / 60.0)
    e = err("G93 G1 X1 F1\nG1 X2\n")
    assert e.message == "F word missing with inverse time G1 move" and e.line == 2


def test_feed_mode_change_clears_the_feed() -> None:
    e = err("G94 F100 G1 X1\nG93 G1 X2 F1\nG94 G1 X3\n")
    assert e.message == "Cannot do G1 with zero feed rate" and e.line == 3


def test_path_control_modes() -> None:
    prog = parse_string("F60\nG61 G1 X1\nG61.1 X2\nG64 P0.05 X3\nG64 X4\n")
    modes = [(m.path_mode, m.blend_tolerance) for m in prog.motions]
    assert modes == [
        (PathMode.EXACT_PATH, None),
        (PathMode.EXACT_STOP, None),
        (PathMode.BLEND, 0.05),
        (PathMode.BLEND, None),
    ]
    inch = parse_string("G20 F1 G64 P0.001 G1 X1\n").motions[0]
    assert inch.blend_tolerance == pytest.approx(0.0254)


def test_events_in_linuxcnc_order() -> None:
    text = "(MSG, start)\nS1000 M3\nT3 M6\nM8\nM7\nM9\nG4 P1.5\nM5\nM1\nM0\nM30\nG0 X1\n"
    items = parse_string(text).items
    got = [(it.line, it.kind) for it in items]
    assert got == [
        (1, "message"),
        (2, "spindle"),
        (3, "tool"),
        (3, "tool"),
        (4, "coolant"),
        (5, "coolant"),
        (6, "coolant"),
        (7, "dwell"),
        (8, "spindle"),
        (9, "pause"),
        (10, "pause"),
        (11, "end"),
    ]  # nothing after M30 runs
    assert items[1].data == {"state": "cw", "speed": 1000.0}
    assert items[2].data == {"select": 3} and items[3].data == {"change": 3}
    assert items[5].data == {"mist": True, "flood": True}
    assert items[6].data == {"mist": False, "flood": False}
    assert isinstance(items[7], Dwell) and items[7].seconds == 1.5
    assert isinstance(items[9], Event) and items[9].data == {"optional": True}
    assert items[11].event is EventKind.PROGRAM_END and items[11].data == {"code": "M30"}


def test_zero_length_moves_are_dropped() -> None:
    prog = parse_string("G0 X0 Y0\nF100 G1 X0\nG1 X1\n")
    assert len(prog.motions) == 1


def test_line_numbers_follow_source_lines() -> None:
    prog = parse_string("\n(comment)\nN10 G0 X1\n\nG0 X2\n")
    assert [m.line for m in prog.motions] == [3, 5]
    assert prog.source_lines == 5


def test_rapid_has_no_feed_and_lines_get_mm_per_s() -> None:
    prog = parse_string("G0 X1\nG1 X2 F1200\n")
    assert isinstance(prog.motions[0], RapidMove)
    assert math.isclose(prog.motions[1].feed, 20.0)


def test_axis_absent_from_the_machine_cannot_be_programmed() -> None:
    from cnc_emu.config import load_machine, machine_from_dict, machine_to_dict

    d = machine_to_dict(load_machine("default"))
    del d["axes"]["z"]
    xy = machine_from_dict(d, file="xy.toml")
    parse_string("G0 X1 Y1\n", machine=xy)
    for text in ("G0 X1 Z1\n", "G1 Z1 F10\n", "F10\nG1 X1\nZ1\n"):
        with pytest.raises(GcodeError, match="Axis Z is not configured on this machine"):
            parse_string(text, machine=xy)
