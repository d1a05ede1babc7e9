"""The jerk-bounded optimum (casadi/IPOPT) as a reference: right on a line, never beaten."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cnc_emu.config import load_machine
from cnc_emu.geometry import Line, Path, PathSegment, SegmentKind
from cnc_emu.planning import get_planner
from cnc_emu.samples.curves import rose_curve

pytest.importorskip("casadi")
from cnc_emu.bench.optimum import jerk_optimum, solution_ratios  # noqa: E402


def _ruckig(distance: float, v: float, a: float, j: float) -> float:
    ruckig = pytest.importorskip("ruckig")
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.current_velocity = inp.current_acceleration = [0.0]
    inp.target_velocity = inp.target_acceleration = [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, traj)
    return float(traj.duration)


def test_a_line_along_one_axis_takes_ruckigs_time() -> None:
    # along x only x's limits bind: a one-axis jerk-limited problem that ruckig solves exactly
    m = load_machine("default")
    x = m.axes["x"]
    feed = 150.0
    path = Path.from_segments(
        [PathSegment(Line(np.zeros(3), np.array([40.0, 0, 0])), SegmentKind.FEED, feed, 1)]
    )
    opt = jerk_optimum(path, m, ds_max=0.2)
    ref = _ruckig(40.0, min(feed, x.max_velocity), x.max_accel, x.max_jerk)
    assert opt.status == "ok"
    # measured 2026-12-22: 0.9 % above ruckig (a linear in s between the transcription's points
    # cannot follow a constant jerk in time exactly), and never below it
    assert ref <= opt.time_s <= ref * 1.015, (opt.time_s, ref)
    assert opt.accel_ratio <= 1.01 and opt.jerk_ratio <= 1.05, (opt.accel_ratio, opt.jerk_ratio)


def test_no_planner_beats_the_optimum_on_a_rose() -> None:
    m = load_machine("default")
    path = Path.from_segments([PathSegment(rose_curve(3, 15.0, 120), SegmentKind.FEED, 150.0, 1)])
    opt = jerk_optimum(path, m, ds_max=0.5)
    assert opt.status == "ok"
    assert opt.accel_ratio <= 1.02 and opt.jerk_ratio <= 1.10, (opt.accel_ratio, opt.jerk_ratio)
    for name in ("tfss", "scd"):
        t = get_planner(name).plan(path, m).duration
        # the planners keep the limits, so the optimum is a floor (less its discretization, which
        # errs on the slow side by about 1 % on a line)
        assert t >= opt.time_s * 0.985, (name, t, opt.time_s)


def test_the_check_sees_a_profile_over_the_limits() -> None:
    m = load_machine("default")
    path = Path.from_segments(
        [PathSegment(Line(np.zeros(3), np.array([10.0, 0, 0])), SegmentKind.FEED, 150.0, 1)]
    )
    s = np.linspace(0.0, 10.0, 101)
    a_max = m.axes["x"].max_accel
    a = np.full_like(s, 2.0 * a_max)  # twice the acceleration limit, constant
    v = np.sqrt(2.0 * a * s)
    ra, _ = solution_ratios(path, m, s, v, a)
    assert ra == pytest.approx(2.0, rel=1e-9)


def test_a_tangential_jerk_machine_is_refused() -> None:
    m = load_machine("default")
    m = dataclasses.replace(m, planning=dataclasses.replace(m.planning, jerk="tangential"))
    path = Path.from_segments(
        [PathSegment(Line(np.zeros(3), np.array([10.0, 0, 0])), SegmentKind.FEED, 150.0, 1)]
    )
    with pytest.raises(ValueError, match="jerk = 'axis'"):
        jerk_optimum(path, m)


def test_the_tangential_option_bounds_dv_dt_on_a_diagonal() -> None:
    # on a 45° diagonal in XY the axis limits alone allow √2 × the machine's tangential accel and
    # jerk; with tangential=True the machine's 2,500 mm/s² and 50,000 mm/s³ bind, and the problem
    # is the one-dimensional one that ruckig solves exactly with those limits
    m = load_machine("hsc")
    end = np.array([30.0, 30.0, 0.0])
    path = Path.from_segments([PathSegment(Line(np.zeros(3), end), SegmentKind.FEED, 300.0, 1)])
    free = jerk_optimum(path, m, ds_max=0.3)
    held = jerk_optimum(path, m, ds_max=0.3, tangential=True)
    assert free.status == held.status == "ok"
    assert free.tan_accel_ratio > 1.3, free.tan_accel_ratio  # uses the diagonal's √2
    assert held.tan_accel_ratio <= 1.01 and held.tan_jerk_ratio <= 1.05, (
        held.tan_accel_ratio,
        held.tan_jerk_ratio,
    )
    ref = _ruckig(float(np.linalg.norm(end)), 300.0, m.max_accel, m.max_jerk)
    assert ref <= held.time_s <= ref * 1.015, (held.time_s, ref)
    assert held.time_s > free.time_s * 1.05
