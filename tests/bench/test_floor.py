"""The jerk floor at G64 corners (cnc_emu/bench/floor.py): its pieces against ruckig and against
a re-integration, and never above what TFSS does while keeping the limits and P."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cnc_emu.bench import floor as F
from cnc_emu.config import load_machine
from cnc_emu.gcode import parse_string
from cnc_emu.geometry import Line, Path, PathSegment, SegmentKind
from cnc_emu.planning import get_planner


def _ruckig_reversal(w: float, acc: float, jerk: float) -> tuple[float, float]:
    """ruckig's minimum-time change of a velocity from +w to −w (acceleration 0 at both ends):
    (duration, deviation from the V at mid-time)."""
    ruckig = pytest.importorskip("ruckig")
    inp = ruckig.InputParameter(1)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [w], [0.0]
    inp.target_velocity, inp.target_acceleration = [-w], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [10 * w], [acc], [jerk]
    traj = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, traj)
    half = traj.duration / 2.0
    pos = traj.at_time(half)[0][0]
    return float(traj.duration), w * half - pos


@pytest.mark.parametrize(("w", "acc"), [(5.0, 2500.0), (40.0, 2500.0), (20.0, 800.0)])
def test_the_reversal_is_ruckigs(w: float, acc: float) -> None:
    # with and without an acceleration phase (40 mm/s: √(2·40·50000) > 2500)
    dur, dip = F.reversal_dip(w, 50000.0, acc)
    r_dur, r_dip = _ruckig_reversal(w, acc, 50000.0)
    assert dur == pytest.approx(r_dur, rel=1e-9)
    assert dip == pytest.approx(r_dip, rel=1e-7)


def test_the_band_lp_holds_its_band_when_integrated_finely() -> None:
    width, t, x0, jerk = F.band_solution(1.8, 8.0, 8.0, 4.0)
    assert np.all(np.abs(jerk) <= 1.0 + 1e-9)
    # integrate the LP's jerk 50 steps per interval, independently of the LP's state matrices
    n, v, a = x0
    es, accs = [], []
    for k, h in enumerate(np.diff(t)):
        for tt in np.linspace(t[k], t[k + 1], 51)[1:]:
            dt = h / 50
            n, v, a = (
                n + v * dt + a * dt**2 / 2 + jerk[k] * dt**3 / 6,
                v + a * dt + jerk[k] * dt**2 / 2,
                a + jerk[k] * dt,
            )
            es.append(n + 1.8 * abs(tt))
            accs.append(a)
    e0 = x0[0] + 1.8 * abs(t[0])
    es = np.array([e0, *es])
    assert es.max() - es.min() <= width * 1.01 + 1e-9, (es.max() - es.min(), width)
    assert np.max(np.abs(accs)) <= 4.0 * 1.001


def test_the_minimum_time_reversal_is_feasible_but_not_the_narrowest() -> None:
    # the bang-bang reversal at w̃ = (3/√2)^(2/3) deviates by exactly the band: the LP must fit it
    w_bb = (3.0 / math.sqrt(2.0)) ** (2.0 / 3.0)
    assert F.reversal_dip(w_bb, 1.0)[1] == pytest.approx(1.0, rel=1e-12)
    width = F.min_band(w_bb, 8.0, 8.0)
    assert width <= 1.0 + 1e-6
    # measured 2026-12-22: 0.768 — a wind-up outwards before the turn does better
    assert width < 0.9, width
    # the table's speed is then above the bang-bang's, and a longer window changes it by < 1 %
    w8 = F.max_transverse_speed(1e4, 1e4)
    assert w8 > w_bb
    F_window = F.WINDOW
    try:
        F.WINDOW = 16.0
        w16 = F.max_transverse_speed(1e4, 1e4, n=200)
    finally:
        F.WINDOW = F_window
    assert w16 == pytest.approx(w8, rel=0.01)


def _corner(theta_deg: float, arm: float, tol: float) -> Path:
    h = math.radians(theta_deg) / 2.0
    p0 = np.array([-arm * math.cos(h), -arm * math.sin(h), 0.0])
    p2 = np.array([arm * math.cos(h), -arm * math.sin(h), 0.0])
    mid = np.zeros(3)
    segs = [
        PathSegment(Line(p0, mid), SegmentKind.FEED, 400.0, 1, blend_tolerance=tol),
        PathSegment(Line(mid, p2), SegmentKind.FEED, 400.0, 2, blend_tolerance=tol),
    ]
    return Path.from_segments(segs)


def test_a_corner_cap_is_above_the_minimum_time_reversal_and_short_arms_get_none() -> None:
    m = load_machine("hsc")
    caps = F.corner_caps(_corner(30.0, 5.0, 0.02), m)
    assert len(caps) == 1 and caps[0].moves == 0
    # the normal is along y: J_n = 50,000; band 2P/cos 15°; the bang-bang reversal fits it
    band = 2 * 0.02 / math.cos(math.radians(15.0))
    w_bb = (3 * band / math.sqrt(2.0)) ** (2.0 / 3.0) * 50000.0 ** (1.0 / 3.0)
    v_bb = w_bb / math.sin(math.radians(15.0))
    assert v_bb <= caps[0].v <= 1.5 * v_bb, (caps[0].v, v_bb)
    # arms whose drop across the corner is within the band can be cut by a chord: no cap
    assert F.corner_caps(_corner(30.0, 0.05, 0.02), m) == []


def test_a_straight_move_takes_its_trapezoid() -> None:
    m = load_machine("hsc")
    path = Path.from_segments(
        [PathSegment(Line(np.zeros(3), np.array([50.0, 0, 0])), SegmentKind.FEED, 100.0, 1)]
    )
    fl = F.time_floor(path, m)
    assert fl.time_s == pytest.approx(50.0 / 100.0 + 100.0 / m.max_accel, rel=1e-12)


ZIGZAG = "\n".join(
    ["G21 G90 G64 P0.02", "G0 X0 Y0 Z0", "G1 F3000"]
    + [f"G1 X{0.6 * (k + 1):.3f} Y{0.35 * (k % 2) + 0.1 * (k % 3):.3f}" for k in range(40)]
    + ["M2"]
)


def test_tfss_never_passes_a_corner_faster_than_its_cap() -> None:
    # TFSS keeps the axis limits and stays within P: if it passed a corner faster than the floor's
    # cap, the floor would be wrong
    m = load_machine("hsc")
    prog = parse_string(ZIGZAG, "zigzag", m)
    off = Path.from_program(prog, m, smoothing="off")
    path = Path.from_program(prog, m, smoothing="compress")
    prof = get_planner("tfss").plan(path, m)
    t = np.arange(0.0, prof.duration, 2e-4)
    s, v, _, _ = prof.at(t)
    xyz = path.position(s)
    # TFSS's blends cut inside the corners, so the caps for such paths (outside=False) hold too
    both = {o: [c for c in F.corner_caps(off, m, outside=o) if c.moves == 0] for o in (True, False)}
    assert len(both[True]) == len(both[False]) >= 30
    for caps in both.values():
        for c in caps:
            near = np.linalg.norm(xyz - off.position(c.s), axis=1) <= 0.05  # one pass each
            assert near.any()
            assert float(np.min(v[near])) <= c.v, (c, float(np.min(v[near])))
    assert all(a.v > b.v for a, b in zip(both[True], both[False], strict=True))
    assert F.time_floor(off, m, both[True]).time_s <= prof.duration


def test_the_floor_does_not_stop_where_only_the_planners_do() -> None:
    # a rapid into a collinear feed: the planners stop between them, the program does not (and
    # LinuxCNC blends them); a dwell is the program's own stop
    m = load_machine("hsc")
    text = "G21 G90 G64 P0.02\nG0 X0 Y0 Z0\nG0 X20\nG1 X40 F6000\n{}G1 X60\nM2"
    floors = []
    for dwell in ("", "G4 P0.5\n"):
        prog = parse_string(text.format(dwell), "rapid-feed", m)
        off = Path.from_program(prog, m, smoothing="off")
        assert off.junctions[0].stop  # the planners' stop at the rapid → feed change
        floors.append(F.time_floor(off, m).time_s)
    v, a = 100.0, m.max_accel
    # the rapid: from rest, a triangle down to the feed at X20 (no stop there)
    peak = math.sqrt(v * v / 2 + a * 20.0)
    rapid = peak / a + (peak - v) / a
    # then 40 mm at the feed down to rest at X60, or 20 + 20 mm with a stop at X40
    assert floors[0] == pytest.approx(rapid + (40.0 - v * v / (2 * a)) / v + v / a, rel=1e-12)
    first = (20.0 - v * v / (2 * a)) / v + v / a
    second = (20.0 - v * v / a) / v + 2 * v / a
    assert floors[1] == pytest.approx(rapid + first + 0.5 + second, rel=1e-12)  # and the dwell
