"""Canned cycles beyond the rs274 fixtures: G88's pause and retract, exact-path feeds, events."""

from __future__ import annotations

import pytest

from cnc_emu.errors import GcodeError
from cnc_emu.gcode import Dwell, Event, EventKind, LineMove, PathMode, RapidMove, parse_string


def test_g88_pauses_then_retracts_to_the_clear_height() -> None:
    prog = parse_string("G21 F100 S500 M3\nG0 X0 Y0 Z10\nG98 G88 X5 Y5 Z-2 R1 P0.5\nM2\n")
    items = [it for it in prog.items if it.line == 3]
    kinds = [
        it.kind if not isinstance(it, Event) else f"{it.kind}:{it.data.get('state', '')}"
        for it in items
    ]
    assert kinds == [
        "rapid",
        "rapid",
        "line",
        "dwell",
        "spindle:off",
        "pause:",
        "spindle:cw",
        "rapid",
    ]
    assert items[-1].end == (5.0, 5.0, 10.0)  # LinuxCNC leaves this retract to the operator
    assert isinstance(items[3], Dwell) and items[3].seconds == 0.5


def test_cycle_feeds_run_exact_path_and_restore_the_mode() -> None:
    prog = parse_string("G21 G64 P0.1 F300\nG0 Z5\nG81 X1 Y1 Z-1 R1\nG80\nG1 X9\n")
    lines = [it for it in prog.items if isinstance(it, LineMove)]
    assert lines[0].path_mode is PathMode.EXACT_PATH and lines[0].blend_tolerance is None
    assert lines[-1].path_mode is PathMode.BLEND and lines[-1].blend_tolerance == 0.1


def test_g86_stops_and_restarts_the_spindle_around_the_retract() -> None:
    prog = parse_string("G21 F100 S900 M4\nG0 Z10\nG86 X2 Y2 Z-1 R1 P1\n")
    tail = prog.items[-3:]
    assert isinstance(tail[0], Event) and tail[0].event is EventKind.SPINDLE
    assert tail[0].data["state"] == "off"
    assert isinstance(tail[1], RapidMove) and tail[1].end[2] == 1.0
    assert tail[2].data == {"state": "ccw", "speed": 900.0}


@pytest.mark.parametrize("code", ["G84", "G87"])
def test_spindle_synchronised_cycles_are_rejected_clearly(code: str) -> None:
    with pytest.raises(GcodeError) as info:
        parse_string(f"G21 F100 S100 M3\n{code} X1 Y1 Z-1 R1\n", "c.ngc")
    assert info.value.line == 2 and "not supported" in info.value.message


def test_g96_g97_are_spindle_events_and_g7_halves_x() -> None:
    prog = parse_string("G21 G18 G7 F100\nG96 D2500 S120 M3\nG0 X50 Z2\nG97 S800\nG8 G0 X50\n")
    css = [it.data for it in prog.items if isinstance(it, Event) and "css" in it.data]
    assert css == [
        {"state": "off", "speed": 120.0, "css": True, "max_rpm": 2500.0},  # M3 comes after S
        {"state": "cw", "speed": 800.0, "css": False},
    ]
    rapids = [it.end for it in prog.items if isinstance(it, RapidMove)]
    assert rapids == [(25.0, 0.0, 2.0), (50.0, 0.0, 2.0)]  # G7: diameter 50; G8: radius 50


def test_compensation_corner_arc_is_checked_against_the_soft_limits() -> None:
    from cnc_emu.config import load_machine

    machine = load_machine("default")
    xmax = machine.axes["x"].max
    # a reversal 2 mm inside the X limit: every line ends inside, but the tool goes round the
    # end on an arc of radius 3 that bulges 1 mm past the limit
    text = f"G21 F300\nG0 X{xmax - 20} Y0\nG41.1 D6\nG1 X{xmax - 10} Y0\nG1 X{xmax - 2}\n"
    parse_string(text, "ok.ngc", machine)
    with pytest.raises(GcodeError) as info:
        parse_string(text + f"G1 X{xmax - 10}\n", "lim.ngc", machine)
    assert info.value.line == 6 and "limit" in info.value.message
