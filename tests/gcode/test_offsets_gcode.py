"""Work offsets and stored positions: G92 family, G54-G59.3 with G10 L2/L20, G53, G28/G30."""

from __future__ import annotations

import pytest

from cnc_emu.gcode import parse_string


def ends(text: str) -> list[tuple[float, float, float]]:
    return [m.end for m in parse_string(text).motions]


def test_g92_shifts_all_coordinate_systems() -> None:
    got = ends("G0 X10 Y10\nG92 X0 Y0\nG0 X5 Y5\nG55 G0 X1\nG92.1 G54 G0 X1 Y1\n")
    assert got == [(10, 10, 0), (15, 15, 0), (11, 15, 0), (1, 1, 0)]


def test_g92_2_suspends_and_g92_3_restores() -> None:
    got = ends("G0 X10\nG92 X0\nG92.2\nG0 X1\nG92.3\nG0 X1\n")
    assert got == [(10, 0, 0), (1, 0, 0), (11, 0, 0)]


def test_g92_parameters() -> None:
    prog = parse_string("G0 X10\nG92 X4\nG0 X[#5211] Y[#5210]\n")
    assert prog.motions[-1].end == (6.0 + 6.0, 1.0, 0.0)  # program X6 + G92 offset 6


def test_coordinate_systems_and_g10() -> None:
    text = (
        "G10 L2 P2 X100 Y50 Z-10\nG55 G0 X0 Y0 Z0\nG10 L2 P0 X10\nG0 X0\n"
        "G10 L2 P9 Y-20\nG59.3 G0 X1 Y1\nG54 G0 X2 Y2 Z2\n"
    )
    assert ends(text) == [(100, 50, -10), (10, 50, -10), (1, -19, -10), (2, 2, 2)]


def test_g10_l20_sets_offset_from_current_position() -> None:
    got = ends("G0 X7 Y3\nG10 L20 P1 X0 Y0\nG0 X1 Y1\n")
    assert got == [(7, 3, 0), (8, 4, 0)]


def test_g53_moves_in_machine_coordinates_for_one_block() -> None:
    got = ends("G10 L2 P1 X5\nG0 X0\nG53 G0 X1\nG0 X2\n")
    assert got == [(5, 0, 0), (1, 0, 0), (7, 0, 0)]


def test_g28_g30_stored_positions() -> None:
    text = "G0 X10 Y20 Z30\nG28.1\nG0 X1 Y2 Z3\nG30.1\nG0 X-5 Y-5 Z0\nG28\nG30 Z9\n"
    got = ends(text)
    # G28 without axes: to the stored point; G30 Z9: Z to 9 first, then only Z to #5183
    assert got == [(10, 20, 30), (1, 2, 3), (-5, -5, 0), (10, 20, 30), (10, 20, 9), (10, 20, 3)]
    prog = parse_string("G0 X1 Y2 Z3\nG28.1\nG0 X[#5161 + #5162 + #5163]\n")
    assert prog.motions[-1].end[0] == 6.0


def test_offsets_in_inch_programs() -> None:
    got = ends("G20\nG10 L2 P1 X1\nG0 X1\nG92 X0\nG0 X0.5\n")
    assert got[0] == pytest.approx((50.8, 0, 0))
    assert got[1] == pytest.approx((50.8 + 12.7, 0, 0))
