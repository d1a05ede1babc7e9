"""G2/G3: R form (sign), IJK form, full circles, helices, P turns, planes, arc soft limits."""

from __future__ import annotations

import math

import pytest

from cnc_emu.config import load_machine
from cnc_emu.errors import GcodeError
from cnc_emu.gcode import ArcMove, parse_string


def arc(text: str, setup: str = "G21 G90 G17 G94 F600\nG0 X0 Y0 Z0\n") -> ArcMove:
    moves = [m for m in parse_string(setup + text).motions if isinstance(m, ArcMove)]
    assert len(moves) == 1
    return moves[0]


def sweep_angle(a: ArcMove) -> float:
    """Signed sweep of an XY arc computed independently from start/center/end and turns."""
    a0 = math.atan2(a.start[1] - a.center[1], a.start[0] - a.center[0])
    a1 = math.atan2(a.end[1] - a.center[1], a.end[0] - a.center[0])
    d = (a1 - a0) % (2 * math.pi) if a.turns > 0 else (a0 - a1) % (2 * math.pi)
    if d < 1e-12:
        d = 2 * math.pi
    d += (abs(a.turns) - 1) * 2 * math.pi
    return d if a.turns > 0 else -d


@pytest.mark.parametrize(
    ("code", "r", "center_y", "sweep"),
    [
        ("G2", 5, 0.0, -math.pi),
        ("G3", 5, 0.0, math.pi),
        ("G2", 10, -5 * math.sqrt(3), -math.pi / 3),  # short CW arc: center below the chord
        ("G2", -10, 5 * math.sqrt(3), -(2 * math.pi - math.pi / 3)),  # negative R: long arc
        ("G3", 10, 5 * math.sqrt(3), math.pi / 3),
        ("G3", -10, -5 * math.sqrt(3), 2 * math.pi - math.pi / 3),
    ],
)
def test_r_form_sign_selects_the_arc(code: str, r: float, center_y: float, sweep: float) -> None:
    a = arc(f"{code} X10 Y0 R{r}\n")
    assert a.center == pytest.approx((5.0, center_y, 0.0))
    assert a.turns == (1 if code == "G3" else -1)
    assert sweep_angle(a) == pytest.approx(sweep)
    radius = math.dist(a.start, a.center)
    assert radius == pytest.approx(abs(r))
    assert math.dist(a.end, a.center) == pytest.approx(abs(r))


def test_ijk_form_is_incremental_by_default_and_absolute_with_g90_1() -> None:
    assert arc("G0 X2 Y2\nG3 X12 Y2 I5 J0\n").center == pytest.approx((7.0, 2.0, 0.0))
    assert arc("G0 X2 Y2\nG90.1 G3 X12 Y2 I7 J2\n").center == pytest.approx((7.0, 2.0, 0.0))


def test_full_circle_and_p_turns() -> None:
    full = arc("G0 X10\nG3 X10 Y0 I-10 J0\n")
    assert full.turns == 1 and sweep_angle(full) == pytest.approx(2 * math.pi)
    three = arc("G0 X10\nG2 X10 Y0 I-10 J0 P3\n")
    assert three.turns == -3 and sweep_angle(three) == pytest.approx(-6 * math.pi)


def test_helix_keeps_center_in_the_start_plane() -> None:
    a = arc("G0 X10 Z5\nG3 X-10 Y0 Z-5 I-10 J0 P2\n")
    assert a.center == pytest.approx((0.0, 0.0, 5.0))
    assert a.end == pytest.approx((-10.0, 0.0, -5.0))
    assert a.normal == (0.0, 0.0, 1.0) and a.turns == 2


def test_helix_inverse_time_feed_uses_the_helix_length() -> None:
    a = arc("G0 X10\nG93 G3 X10 Y0 Z-4 I-10 J0 F2\n")
    length = math.hypot(2 * math.pi * 10.0, 4.0)
    assert a.feed == pytest.approx(length * 2.0 / 60.0)


@pytest.mark.parametrize(
    ("plane", "words", "normal", "center"),
    [
        ("G18", "X10 Z0 I5 K0", (0.0, 1.0, 0.0), (5.0, 0.0, 0.0)),
        ("G19", "Y10 Z0 J5 K0", (1.0, 0.0, 0.0), (0.0, 5.0, 0.0)),
        ("G18", "X10 Z0 R5", (0.0, 1.0, 0.0), None),
    ],
)
def test_other_planes(plane: str, words: str, normal: tuple, center: tuple | None) -> None:
    a = arc(f"{plane} G3 {words}\n")
    assert a.normal == normal
    if center is not None:
        assert a.center == pytest.approx(center)


def _rotate(v: tuple, axis: tuple, angle: float) -> tuple:
    """Rodrigues rotation of ``v`` about the unit ``axis`` (right-hand rule)."""
    c, s = math.cos(angle), math.sin(angle)
    kx, ky, kz = axis
    vx, vy, vz = v
    cross = (ky * vz - kz * vy, kz * vx - kx * vz, kx * vy - ky * vx)
    dot = kx * vx + ky * vy + kz * vz
    return tuple(
        v_i * c + cr_i * s + k_i * dot * (1 - c)
        for v_i, cr_i, k_i in zip(v, cross, axis, strict=True)
    )


@pytest.mark.parametrize(
    ("text", "quarter"),
    [
        ("G18 G3 X5 Z5 I5 K0\n", True),  # CCW about +Y: (z, x) = (0, -5) -> (5, 0)
        ("G18 G2 X5 Z5 I5 K0\n", False),
        ("G19 G3 Y5 Z5 J5 K0\n", False),  # about +X: (y, z) = (-5, 0) -> (0, 5) is 270 deg CCW
        ("G19 G2 Y5 Z5 J5 K0\n", True),
        ("G17 G3 X5 Y5 I5 J0\n", False),
        ("G17 G2 X5 Y5 I5 J0\n", True),
    ],
)
def test_turn_sign_is_the_rotation_about_the_normal(text: str, quarter: bool) -> None:
    a = arc(text)
    sweep = (math.pi / 2 if quarter else 3 * math.pi / 2) * (1 if a.turns > 0 else -1)
    rel = tuple(p - c for p, c in zip(a.start, a.center, strict=True))
    got = tuple(c + r for c, r in zip(a.center, _rotate(rel, a.normal, sweep), strict=True))
    assert got == pytest.approx(a.end, abs=1e-9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("G2 X10 R2\n", "Arc radius too small to reach end point"),
        ("G2 X0 Y0 R5\n", "Current point same as end point of arc"),
        ("G2 X10\n", "R I J K words all missing for arc"),
        ("G2 X10 R5 I5\n", "Mixed radius IJK format for arc"),
        ("G2 X10 I5 K1\n", "K word given for arc in XY plane"),
        ("G2 X10 Y0 I6 J0\n", "Radius to end of arc differs from radius to start:"),
        ("G2 X10 I5 P0\n", "P value should be 1 or greater with G2 or G3"),
        ("G2 X10 I5 P1.5\n", "P value not an integer with M19 G2 or G3"),
        ("G2 X0 Y0 I0 J0\n", "Zero-radius arc:"),
    ],
)
def test_arc_errors(text: str, message: str) -> None:
    with pytest.raises(GcodeError) as info:
        parse_string("G21 G17 F100\n" + text)
    assert info.value.message.startswith(message)
    assert info.value.line == 2


def test_arc_zero_feed() -> None:
    with pytest.raises(GcodeError, match="Cannot make arc with zero feed rate"):
        parse_string("G2 X10 R5\n")


def test_arc_soft_limit_by_true_extent() -> None:
    machine = load_machine("default")  # y in [-100, 100]
    # End points inside, but the arc bulges down to y = -102.1.
    text = "G0 X-50 Y-70\nG1 F600\nG3 X50 Y-70 R55\n"
    parse_string(text, machine=None)
    with pytest.raises(GcodeError) as info:
        parse_string(text, machine=machine)
    assert info.value.line == 3
    assert "would exceed Y's negative limit" in info.value.message
    # The other direction bulges upwards: fine.
    parse_string("G0 X-50 Y-70\nG1 F600\nG2 X50 Y-70 R55\n", machine=machine)
