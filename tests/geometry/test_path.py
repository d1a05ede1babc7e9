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
