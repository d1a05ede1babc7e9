"""Planning real G-code: exact stops (G61/G61.1), G64 P corner tolerance, dwells, rapids, arcs."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.config import load_machine, with_overrides
from cnc_emu.gcode import parse_string
from cnc_emu.geometry import Path
from cnc_emu.planning import get_planner
from cnc_emu.planning.grid import STEP_JERK_SHARE, corner_speed
from cnc_emu.planning.pipeline import tangential_limits
from cnc_emu.planning.verify import check_profile

PROGRAM = """G21 G90 G17 G94
G0 X0 Y0 Z5
G1 Z0 F600
G64 P0.05
G1 X20 F3000
G1 X40 Y1
G2 X50 Y11 I0 J10
G61
G1 X50 Y30
G1 X30 Y30
G64
G4 P0.3
G1 X0 Y30
G0 Z5
M2
"""


@pytest.fixture(scope="module")
def program_path():
    m = load_machine("default")
    return m, Path.from_program(parse_string(PROGRAM, "prog.ngc", m), m)


def _rest_at(prof, s_at: float) -> bool:
    k = np.flatnonzero(np.abs(prof.s - s_at) < 1e-9)
    return bool(len(k)) and float(np.min(prof.v[k])) < 1e-9


@pytest.mark.parametrize("name", ["tfss", "scd"])
def test_gcode_program_stops_and_limits(program_path, name: str) -> None:
    m, path = program_path
    prof = get_planner(name).plan(path, m)
    for i, j in enumerate(path.junctions):
        if j.stop:
            assert _rest_at(prof, path.s_start[i + 1]), (i, j)
    # G61 makes the line-to-line corner at (50, 30) an exact stop
    seg_g61 = [k for k, seg in enumerate(path.segments) if seg.line == 9][0]
    assert path.junctions[seg_g61].stop
    # dwell: at rest for 0.3 s at the end of line 10
    s_d = path.s_start[[k for k, seg in enumerate(path.segments) if seg.line == 10][0] + 1]
    tt = np.linspace(0.0, prof.duration, 400001)
    s, v, _, _ = prof.at(tt)
    rest_t = tt[(np.abs(s - s_d) < 1e-12) & (v < 1e-9)]
    assert rest_t.max() - rest_t.min() >= 0.3 - 1e-3
    chk = check_profile(prof, path, m.period)
    acc_r, jerk_r = chk.axis_ratios(m)
    # TFSS uses each span's exact axis room (up to the machine's tangential limits), SCD the
    # derated shares of the smallest axis limits
    am, jm = (m.max_accel, m.max_jerk) if name == "tfss" else tangential_limits(m)
    assert acc_r <= 1.0 and jerk_r <= 1.0
    assert chk.chord_error <= m.chord_tolerance
    assert chk.tangential_accel <= am * (1 + 1e-3)
    assert chk.feed_ratio <= 1 + 1e-9


def test_corner_speed_follows_the_tolerance_where_it_binds() -> None:
    m = with_overrides(load_machine("default"), {"axes.*.max_jerk": 1e11, "axes.*.max_accel": 1e6})
    t_in = np.array([1.0, 0.0, 0.0])
    t_out = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    tight = corner_speed(t_in, t_out, 0.001, m)
    loose = corner_speed(t_in, t_out, 0.05, m)
    assert 0 < tight < loose
    # junction-deviation formula: v = sqrt(a · δ·sin(θi/2)/(1 − sin(θi/2))), θi interior angle
    sin_h = np.sin(0.5 * (np.pi - 0.3))
    a_min = float(np.min(m.axis_array("max_accel")))
    assert tight == pytest.approx(np.sqrt(a_min * 0.001 * sin_h / (1 - sin_h)), rel=1e-9)
    # with the real jerk limits the setpoint step caps the corner: v·|Δt_k| ≤ η·J_k·T²
    d = load_machine("default")
    v = corner_speed(t_in, t_out, 0.05, d)
    dt = np.abs(t_out - t_in)
    jl = np.asarray(d.axis_array("max_jerk"))
    assert np.max(v * dt / jl) == pytest.approx(STEP_JERK_SHARE * d.period**2, rel=1e-9)
