"""G6.2 (Fanuc) and G5.2/G5.3 (LinuxCNC) NURBS: canonical form, validation, exact evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from geomdl import NURBS

from cnc_emu.config import load_machine
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import NurbsMove, parse_string
from cnc_emu.gcode.nurbs import linuxcnc_knots, sample_nurbs

PRE = "G21 G90 G17 G94 F600\nG0 X0 Y0 Z0\n"
CUBIC = PRE + (
    "G6.2 P4 K0 X0 Y0 Z0 R1\n"
    "K0 X10 Y20 Z1 R2\n"
    "K0 X20 Y-10 Z2 R0.5\n"
    "K0 X30 Y10 Z3\n"
    "K5 X40 Y0 Z0\n"
    "K10\nK10\nK10\nK10\n"
    "G1 X50\n"
)


def nurbs(text: str) -> NurbsMove:
    moves = [m for m in parse_string(text).motions if isinstance(m, NurbsMove)]
    assert len(moves) == 1
    return moves[0]


def test_fanuc_block_to_canonical_nurbs() -> None:
    n = nurbs(CUBIC)
    assert n.line == 3 and n.degree == 3
    assert n.knots == (0, 0, 0, 0, 0.5, 1, 1, 1, 1)
    assert n.points[0] == (0, 0, 0) and n.points[-1] == (40, 0, 0)
    assert n.weights == (1, 2, 0.5, 1, 1)
    assert n.start == (0, 0, 0) and n.end == (40, 0, 0)
    assert n.feed == pytest.approx(10.0)


def test_curve_evaluates_like_geomdl() -> None:
    n = nurbs(CUBIC)
    crv = NURBS.Curve()
    crv.degree = n.degree
    crv.ctrlpts = [list(p) for p in n.points]
    crv.weights = list(n.weights)
    crv.knotvector = list(n.knots)
    u = np.linspace(0, 1, 41)
    ref = np.array([crv.evaluate_single(float(t)) for t in u])
    pts = np.asarray(n.points)
    ours = sample_nurbs(n.degree, n.knots, pts, np.asarray(n.weights), per_span=20)
    u_ours = np.concatenate(
        [np.linspace(0, 0.5, 20, endpoint=False), np.linspace(0.5, 1, 20, False)]
    )
    ref_ours = np.array([crv.evaluate_single(float(t)) for t in u_ours])
    assert np.allclose(ours[:-1], ref_ours, atol=1e-9)
    assert np.allclose(ref[0], n.start) and np.allclose(ref[-1], n.end)


def test_first_point_taken_from_current_position_and_g06_2_spelling() -> None:
    text = PRE + "G0 X5 Y5\nG06.2 K0\nK0 X10 Y10\nK0 X20 Y5\nK0 X30 Y5\nK1\nK1\nK1\nK1\n"
    n = nurbs(text)
    assert n.points[0] == (5, 5, 0) and n.knots == (0, 0, 0, 0, 1, 1, 1, 1)


def test_modal_axes_and_incremental_points() -> None:
    text = PRE + "G91\nG6.2 P3 K0\nK0 X10\nK0 Y10\nK1\nK1\nK1\n"
    n = nurbs(text)
    assert n.degree == 2
    assert n.points == ((0, 0, 0), (10, 0, 0), (10, 10, 0))


def test_any_g_motion_ends_the_mode_and_must_find_it_complete() -> None:
    text = PRE + "G6.2 K0 X0 Y0\nK0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK1\nK1\nG1 X5\n"
    with pytest.raises(GcodeError) as info:
        parse_string(text)
    assert "incomplete" in info.value.message and info.value.line == 9


@pytest.mark.parametrize(
    ("body", "message", "line"),
    [
        ("K0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK1\nK1\nK1\nK1\nK1\n", "too many knots", 11),
        ("K0 X1 Y1\nK-1 X2 Y0\n", "knots must be non-decreasing", 5),
        ("K0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK1\nK0.5\n", "knots must be non-decreasing", 8),
        ("K0 X1 Y1 R0\n", "weight R must be positive", 4),
        ("K0 X1 Y1 R-2\n", "weight R must be positive", 4),
        (
            "K0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK1 X4 Y0\nK1 X5 Y1\nK1 X6 Y0\nK1 X7 Y0\n"
            "K2\nK2\nK2\nK2\n",
            "inner knot multiplicity 4 exceeds degree 3",
            10,
        ),
        ("K1 X1 Y1\nK1 X2 Y0\nK1 X3 Y1\nK2\nK2\nK2\nK2\n", "first 4 knots must be equal", 4),
        ("K0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK1\nK1\nK1\nK2\n", "last 4 knots must be equal", 9),
        ("K0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK0\nK0\nK0\nK0\n", "zero span", 10),
        ("K0 X1 Y1\nK0 X2 Y0\nK1\nK1\nK1\nK1\n", "at least 4 control points", 9),
    ],
)
def test_fanuc_validation_errors(body: str, message: str, line: int) -> None:
    text = PRE + "G6.2 K0 X0 Y0\n" + body + "G1 X9\n"
    with pytest.raises(GcodeError) as info:
        parse_string(text)
    assert message in info.value.message
    assert info.value.line == line


def test_first_point_must_equal_current_position() -> None:
    text = PRE + "G6.2 K0 X1 Y0\nK0 X1 Y1\nK0 X2 Y0\nK0 X3 Y1\nK1\nK1\nK1\nK1\n"
    with pytest.raises(GcodeError) as info:
        parse_string(text)
    assert "first control point must equal the current position" in info.value.message
    assert (info.value.line, info.value.col) == (3, 9)


def test_nurbs_needs_a_feed() -> None:
    with pytest.raises(GcodeError, match="Cannot make a NURBS with 0 feedrate"):
        parse_string("G6.2 K0\n")


def test_linuxcnc_knot_vector() -> None:
    # nurbs_G5_knot_vector_creator: k zeros, 1..n-k+1, k times n-k+2 (n = points - 1)
    assert linuxcnc_knots(6, 4) == [0, 0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1, 1]
    assert linuxcnc_knots(3, 3) == [0, 0, 0, 1, 1, 1]
    assert linuxcnc_knots(5, 3) == [0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1]


def test_g52_block() -> None:
    text = PRE + "G0 Z-1\nG5.2 X0 Y10 P1 L4\nX10 Y10 P1\nX10 Y0 P2\nX20 Y0 P1\nG5.3\n"
    n = nurbs(text)
    assert n.degree == 3 and n.line == 4
    assert n.points == ((0, 0, -1), (0, 10, -1), (10, 10, -1), (10, 0, -1), (20, 0, -1))
    assert n.weights == (1, 1, 1, 2, 1)
    assert n.knots == tuple(linuxcnc_knots(5, 4))


def test_g52_default_order_is_3_and_l_only_raises_it() -> None:
    base = PRE + "G5.2 X0 Y10 P1{L}\nX10 Y10 P1\nX10 Y0 P1\nG5.3\n"
    assert nurbs(base.format(L="")).degree == 2
    assert nurbs(base.format(L=" L2")).degree == 2  # LinuxCNC ignores L <= 3
    assert nurbs(base.format(L=" L4")).degree == 3


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("G5.2 X1\n", "You must specify both X and Y coordinates for Control Points"),
        ("G5.2 X1 Y1 P1\nX2 Y2\n", "Must specify positive weight P for every Control Point"),
        (
            "G5.2 X1 Y1 P1\nG5.2 P2\n",
            "Can specify P without X and Y only for the first control point",
        ),
        ("G5.2 X1 Y1 P1\nG5.3\n", "at least equal to the order L = 3"),
        ("G5.3\n", "Cannot use G5.3 without G5.2 first"),
        ("G5.2 X1 Y1 P1\nX2 Y0 P1\nG1 X3\n", "not closed with G5.3"),
    ],
)
def test_g52_errors(body: str, message: str) -> None:
    with pytest.raises(GcodeError) as info:
        parse_string(PRE + body)
    assert message in info.value.message


def test_g52_and_g62_describe_the_same_curve() -> None:
    g52 = nurbs(PRE + "G5.2 X10 Y20 P2 L4\nX20 Y-10 P1\nX30 Y10 P1\nX40 Y0 P1\nG5.3\n")
    g62 = nurbs(
        PRE + "G6.2 K0 X0 Y0\nK0 X10 Y20 R2\nK0 X20 Y-10\nK0 X30 Y10\nK1 X40 Y0\nK2\nK2\nK2\nK2\n"
    )
    assert g52.points == g62.points and g52.weights == g62.weights
    assert g52.knots == pytest.approx(g62.knots)


def test_soft_limits_follow_the_curve_not_the_control_polygon() -> None:
    machine = load_machine("default")  # x in [-150, 150]
    # The middle control point is outside the travel, the curve (weight 0.2) is not.
    inside = "G6.2 P3 K0 X100 Y0\nK0 X170 Y0 R0.2\nK0 X100 Y10\nK1\nK1\nK1\n"
    prog = parse_string(PRE + "G0 X100\n" + inside, machine=machine)
    n = [m for m in prog.motions if isinstance(m, NurbsMove)][0]
    assert max(p[0] for p in n.points) > 150
    outside = inside.replace("R0.2", "R5")
    with pytest.raises(GcodeError) as info:
        parse_string(PRE + "G0 X100\n" + outside, machine=machine)
    assert info.value.line == 4 and "NURBS move on line 4 would exceed X's positive limit" in (
        info.value.message
    )


def test_limit_sampler_agrees_with_the_geometry_nurbs() -> None:
    from pathlib import Path

    from cnc_emu.gcode import parse_file
    from cnc_emu.geometry.curves import Nurbs

    star = Path(__file__).resolve().parents[2] / "gcode_samples" / "star.ngc"
    n = [m for m in parse_file(star).motions if isinstance(m, NurbsMove)][0]
    curve = Nurbs(n.degree, n.knots, n.points, n.weights)
    ours = sample_nurbs(n.degree, n.knots, np.asarray(n.points), np.asarray(n.weights), 16)
    spans = np.unique(np.asarray(n.knots))
    u = np.concatenate([np.linspace(a, b, 16, endpoint=False) for a, b in zip(spans, spans[1:])])
    ref = curve(u)
    assert np.allclose(ours[:-1], ref, atol=1e-9)


def test_g5_cubic_and_g5_1_quadratic_splines() -> None:
    text = PRE + "G5.1 X10 Y0 I5 J5\nG5 X20 Y0 I2 J4 P-2 Q4\nG5 X30 Y0 P-1 Q-1\n"
    q, c1, c2 = [m for m in parse_string(text).motions if isinstance(m, NurbsMove)]
    assert q.degree == 2 and q.points == ((0, 0, 0), (5, 5, 0), (10, 0, 0))
    assert q.knots == (0, 0, 0, 1, 1, 1)
    assert c1.degree == 3 and c1.points == ((10, 0, 0), (12, 4, 0), (18, 4, 0), (20, 0, 0))
    # I, J omitted: the first control point mirrors the previous G5's second one.
    assert c2.points == ((20, 0, 0), (22, -4, 0), (29, -1, 0), (30, 0, 0))
    with pytest.raises(GcodeError, match="Cannot use axis values without a g code"):
        parse_string(PRE + "G5.1 X10 Y0 I5 J5\nX20 Y0\n")  # not modal in LinuxCNC


def test_comment_only_blocks_inside_a_g6_2_definition_are_skipped() -> None:
    """A (MSG, ...) or comment-only line between the K blocks is no K block: the definition goes
    on as without it (it was a KeyError, found by the fuzz test)."""
    lines = CUBIC.splitlines()
    with_msg = "\n".join(lines[:4] + ["(MSG, halfway)", "(a comment)"] + lines[4:]) + "\n"
    a, b = nurbs(CUBIC), nurbs(with_msg)
    assert (a.knots, a.points, a.weights) == (b.knots, b.points, b.weights)
    with pytest.raises(GcodeError, match="incomplete"):
        parse_string(PRE + "G6.2 P4 K0 X0 Y0 Z0 R1\nK0 X10 Y20 Z1 R2\n(MSG, x)\nG1 X5\n")
