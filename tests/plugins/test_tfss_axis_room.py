"""TFSS's stage-two limits: the exact axis-wise room (pipeline.axis_room) with TFSS_SHARES, on
geometry whose room is known in closed form (the floor 0.9 A / 0.55 J written out, so a changed
share shows)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from cnc_emu_plugins.tfss import TFSS_SHARES

from cnc_emu.config import load_machine
from cnc_emu.geometry import Arc, Line, Path, PathSegment, SegmentKind
from cnc_emu.planning.grid import build_grid
from cnc_emu.planning.pipeline import EXACT_SHARE, axis_room
from cnc_emu.planning.scurve import bell_durations, reachable_peak

M = load_machine("default")  # x, y: 2000 mm/s², 40000 mm/s³; z: 1500, 30000; machine 2000, 40000


def _limits(curve, v: float) -> tuple[float, float]:
    path = Path.from_segments([PathSegment(curve, SegmentKind.FEED, 100.0, 1)])
    grid = build_grid(path, M, 0, 0)
    am, jm = axis_room(grid, np.full(grid.size, v), M, TFSS_SHARES)(np.array([0, grid.size - 1]))
    return float(am[0]), float(jm[0])


def test_a_move_along_x_gets_its_own_axis_limits() -> None:
    assert TFSS_SHARES.exact
    am, jm = _limits(Line([0, 0, 0], [40, 0, 0]), 100.0)
    assert am == pytest.approx(EXACT_SHARE * 2000.0, rel=1e-12)
    assert jm == pytest.approx(EXACT_SHARE * 40000.0, rel=1e-12)


def test_a_diagonal_gets_the_axis_room_up_to_the_machine_limits() -> None:
    # |T_x| = |T_y| = 1/√2: the axes leave √2·0.95·A for a_t, capped by the machine's 2000
    am, jm = _limits(Line([0, 0, 0], [30, 30, 0]), 100.0)
    assert am == pytest.approx(2000.0, rel=1e-12)
    assert jm == pytest.approx(40000.0, rel=1e-12)
    # along z the slower axis decides: 0.95 · 1500 / |T_z|, |T_z| = 0.8
    am, jm = _limits(Line([0, 0, 0], [0, 30, 40]), 100.0)
    assert am == pytest.approx(min(2000.0, EXACT_SHARE * 2000.0 / 0.6, EXACT_SHARE * 1500.0 / 0.8))
    assert am < 2000.0


def test_no_room_left_falls_back_to_the_derated_floor() -> None:
    # a circle of radius 10 mm at the speed where κv² takes the whole x/y acceleration: no room
    # for a_t, so the span gets the floor 0.9 · 1500 (the smallest axis, z), and the mixed term
    # 3κ·v·a_t leaves J below the floor too: 0.55 · 30000
    r = 10.0
    v = float(np.sqrt(2000.0 * r))
    am, jm = _limits(Arc([r, 0, 0], [-r, 0, 0], [0, 0, 0], [0, 0, 1], 1), v)
    assert am == pytest.approx(0.9 * 1500.0, rel=1e-12)
    assert jm == pytest.approx(0.55 * 30000.0, rel=1e-12)


def _arc_window(v_top: float, radius: float):
    """A half circle (one span from rest to rest) and a bound that rises from rest at both ends
    to ``v_top`` in the middle."""
    arc = Arc([radius, 0, 0], [-radius, 0, 0], [0, 0, 0], [0, 0, 1], 1)
    path = Path.from_segments([PathSegment(arc, SegmentKind.FEED, 100.0, 1)])
    grid = build_grid(path, M, 0, 0)
    x = grid.s / grid.s[-1]
    return grid, v_top * np.sqrt(np.clip(4.0 * x * (1.0 - x), 0.0, 1.0))


def _span(grid, v, machine) -> tuple[float, float, float]:
    """(A_t, J_t, duration of the span's bell) of the whole window as one span."""
    am, jm = axis_room(grid, v, machine, TFSS_SHARES)(np.array([0, grid.size - 1]))
    d = np.array([grid.s[-1] - grid.s[0]])
    peak = reachable_peak(v[:1], v[-1:], d, np.array([np.max(v)]), am[0], jm[0])
    t = bell_durations(v[:1], v[-1:], peak, d, am[0], jm[0])
    return float(am[0]), float(jm[0]), float(t[0])


def test_a_bound_above_what_the_bell_reaches_leaves_the_room_alone() -> None:
    # on a half circle of radius 400 mm the bell from rest to rest peaks near 1263 mm/s; a
    # higher bound (e.g. from a higher max_feed) must not charge the span's room with the
    # centripetal terms of feeds the bell never reaches (the room at the bound made the span
    # 1.1 % slower with the bound's top at 2000 than at 1300 mm/s)
    at_1300 = _span(*_arc_window(1300.0, 400.0), M)
    at_1500 = _span(*_arc_window(1500.0, 400.0), M)
    at_2000 = _span(*_arc_window(2000.0, 400.0), M)
    assert at_2000 == pytest.approx(at_1500, rel=1e-9)
    assert at_2000[2] <= at_1300[2] * 1.005


@pytest.mark.parametrize("factor", [1.4, 2.0])
def test_a_higher_acceleration_limit_does_not_slow_the_span(factor: float) -> None:
    # on a half circle of radius 100 mm the mixed jerk term 3κ·v·A_t grows with A_t: taking the
    # whole acceleration room left the bell less jerk and made it 3.2 % slower at 2× the
    # acceleration limits than at 1.4×; the span's limits trade the two (issue 11)
    grid, v = _arc_window(400.0, 100.0)

    def scaled(f: float):
        axes = {k: dataclasses.replace(a, max_accel=a.max_accel * f) for k, a in M.axes.items()}
        return dataclasses.replace(M, axes=axes, max_accel=M.max_accel * f)

    slow, fast = _span(grid, v, scaled(factor / 1.4)), _span(grid, v, scaled(factor))
    assert fast[2] <= slow[2] * 1.005


def test_the_compiled_room_is_the_numpy_room(monkeypatch) -> None:
    from cnc_emu.planning import jit

    grid, v = _arc_window(400.0, 100.0)
    rng = np.random.default_rng(3)
    ci = np.unique(np.concatenate(([0, grid.size - 1], rng.choice(grid.size, 6))))
    got = []
    for compiled in (True, False):
        monkeypatch.setattr(jit, "HAVE_NUMBA", compiled)
        got.append(axis_room(grid, v, M, TFSS_SHARES)(ci))
    assert np.array_equal(got[0][0], got[1][0]) and np.array_equal(got[0][1], got[1][1])
