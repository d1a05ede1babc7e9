"""Path construction: junction kinds, stops, global arc length."""

import math

import numpy as np
import pytest

from cnc_emu.config import load_machine
from cnc_emu.gcode.program import ArcMove, Dwell, LineMove, PathMode, Program, RapidMove
from cnc_emu.geometry import Path, SegmentKind


def test_junctions_and_stops():
    m = load_machine("default")
    items = (
        RapidMove(1, (0, 0, 0), (10, 0, 0)),
        LineMove(2, (10, 0, 0), (20, 0, 0), feed=50.0),
        # tangent arc: leaves along +x, turns CCW about z
        ArcMove(3, (20, 0, 0), (30, 10, 0), center=(20, 10, 0), turns=1, feed=50.0),
        LineMove(4, (30, 10, 0), (30, 20, 0), feed=50.0),  # tangent again (arc ends going +y)
        LineMove(5, (30, 20, 0), (40, 20, 0), feed=900.0),  # 90° corner; feed capped
        Dwell(6, 0.5),
        LineMove(7, (40, 20, 0), (50, 20, 0), feed=50.0, path_mode=PathMode.EXACT_STOP),
        LineMove(8, (50, 20, 0), (60, 20, 0), feed=50.0),
    )
    path = Path.from_program(Program(items), m, smoothing="off")
    assert [s.kind for s in path.segments][:2] == [SegmentKind.RAPID, SegmentKind.FEED]
    j = path.junctions
    assert j[0].stop  # rapid -> feed
    assert j[1].tangent and not j[1].stop
    assert j[2].tangent
    assert not j[3].tangent and j[3].turn_angle == pytest.approx(math.pi / 2)
    assert not j[3].stop
    assert j[4].stop and j[4].dwell_s == 0.5
    assert j[5].stop  # G61.1 on line 7
    assert path.segments[4].feed == m.max_feed
    assert path.segments[0].feed == pytest.approx(250.0)  # rapid along x at x's max velocity
    assert path.length == pytest.approx(10 + 10 + 5 * math.pi + 10 + 10 + 10 + 10)
    idx, local = path.locate([0.0, 15.0, path.length])
    assert idx.tolist() == [0, 1, 6] and local[1] == pytest.approx(5.0)
    np.testing.assert_allclose(path.position([15.0])[0], [15, 0, 0])


def test_a_user_nurbs_with_a_corner_at_a_knot_is_rejected_with_its_line() -> None:
    """A cubic G6.2 whose inner knot has multiplicity 3 is only C0 there: where its control
    polygon turns at that knot's control point, the curve has a corner inside one curve that
    no planner sees as a junction (the setpoints' jerk reached ~600x the limit at such a knot).
    It is rejected at the block's line, before any motion; with a straight polygon through
    that point it is accepted."""
    from cnc_emu.errors import GcodeError
    from cnc_emu.gcode import parse_string

    m = load_machine("default")

    def prog(after: list[tuple[int, int]]) -> str:
        # knots 0 0 0 0 1 1 1 2 2 2 2: the curve passes through (10, 0) at the triple knot 1
        pts = [(3, 0), (6, 0), (10, 0), *after]
        knots = [0, 0, 0, 1, 1, 1]
        lines = ["G21 G90 G64", "G0 X0 Y0 Z0", "G6.2 P4 K0 X0 Y0 Z0 R1 F600"]
        lines += [f"K{k} X{x} Y{y} Z0 R1" for k, (x, y) in zip(knots, pts)]
        return "\n".join([*lines, "K2", "K2", "K2", "K2", "M2"]) + "\n"

    corner = prog([(10, 4), (10, 8), (10, 12)])  # legs (4, 0) then (0, 4): 90°
    with pytest.raises(GcodeError, match=r"corner\.ngc:3:1: the NURBS has a corner at knot"):
        Path.from_program(parse_string(corner, "corner.ngc", m), m)
    straight = prog([(14, 0), (18, 0), (22, 0)])
    path = Path.from_program(parse_string(straight, "straight.ngc", m), m)
    assert path.length == pytest.approx(22.0, rel=1e-9)


@pytest.mark.parametrize(
    "block",
    ["G5 X3.2 Y0.5 I0 J0 P-1 Q1", "G5.2 X0 Y0 P1 L3\nX2 Y1 P1\nX3.2 Y0.5 P1\nG5.3"],
)
def test_a_user_curve_without_a_tangent_at_an_end_is_rejected_with_its_line(block) -> None:
    """A G5 whose I J are 0, or a G5.2 that repeats the current point, has zero parametric speed
    at its start: no tangent there, and near it the arc-length inverse loses its slope (the
    setpoints' jerk reached 16-460x the limit at such junctions). Rejected at its line, before
    any motion."""
    from cnc_emu.errors import GcodeError
    from cnc_emu.gcode import parse_string

    m = load_machine("hsc")
    text = f"G21 G90 G17 G61\nG0 X0 Y0 Z0\nF1200\n{block}\nG1 X6 Y0\nM2\n"
    with pytest.raises(GcodeError, match=r"z\.ngc:4:1: the NURBS has no tangent at u=0 "):
        Path.from_program(parse_string(text, "z.ngc", m), m)
