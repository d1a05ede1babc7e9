"""TFSS's stage-two limits: the exact axis-wise room (pipeline.axis_room) with TFSS_SHARES, on
geometry whose room is known in closed form (the floor 0.9 A / 0.55 J written out, so a changed
share shows)."""

from __future__ import annotations

import numpy as np
import pytest
from cnc_emu_plugins.tfss import TFSS_SHARES

from cnc_emu.config import load_machine
from cnc_emu.geometry import Arc, Line, Path, PathSegment, SegmentKind
from cnc_emu.planning.grid import build_grid
from cnc_emu.planning.pipeline import EXACT_SHARE, axis_room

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
