"""Window joins: a window whose look-ahead cannot keep the committed feed never makes it step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from cnc_emu_plugins.tfss import TFSS_SHARES, mttp_stage_one

from cnc_emu.config import load_machine
from cnc_emu.gcode import parse_string
from cnc_emu.geometry import Path
from cnc_emu.planning.pipeline import plan_chunks

# a long zig-zag of G1 moves under G64: many corners, so a run spans several windows
PROGRAM = (
    "G21 G90 G64 P0.05\nG0 X0 Y0 Z0\nF6000\n"
    + "".join(
        f"G1 X{(1.2 * k if row % 2 == 0 else 120.0 - 1.2 * k):.3f} "
        f"Y{4.0 * row + (k % 2) * 1.0:.3f}\n"
        for row in range(8)
        for k in range(1, 100)
    )
    + "M2\n"
)


def _later_window_sees_less(lower: float):
    """TFSS's stage one, but every window after the first of a run gets a bound `lower` times
    the true one at its first points: as a window whose look-ahead found a constraint the
    window that committed its start could not see."""
    reach = mttp_stage_one("reach")

    def run(grid, machine, alpha_start, vmax):
        so = reach(grid, machine, alpha_start, vmax)
        if grid.s[0] > 1e-9:
            v = so.v.copy()
            v[:3] *= lower
            so = dataclasses.replace(so, v=v)
        return so

    return run


@pytest.mark.parametrize("lower", [0.999, 0.97, 0.8])
def test_the_feed_is_continuous_across_windows(lower):
    m = load_machine("default")
    path = Path.from_program(parse_string(PROGRAM, "<zigzag>", m), m)
    chunks = list(
        plan_chunks(
            path,
            m,
            _later_window_sees_less(lower),
            merge="scan",
            shares=TFSS_SHARES,
            window_factor=0.5,
        )
    )
    assert len(chunks) >= 3, len(chunks)
    steps = [
        (float(a.s[-1]), float(a.v[-1]), float(b.v[0]))
        for a, b in zip(chunks, chunks[1:], strict=False)
        if abs(float(b.v[0]) - float(a.v[-1])) > 1e-6
    ]
    assert not steps, f"feed steps at window joins (s, before, after): {steps[:5]}"
    for c in chunks:
        assert np.all(np.isfinite(c.v)) and np.all(c.v >= -1e-9)


@pytest.mark.parametrize("planner", ["tfss", "scd"])
def test_a_ramp_from_a_corner_into_a_slow_arc_is_refined_not_crawled(planner) -> None:
    """A fast line, a sharp corner (feed cap ~0.001 mm/s), then a full circle at F62: the first
    grid interval of the circle ramps from the corner's cap to 1.03 mm/s. With the refinement's
    feed step taken from the window's top feed (57 mm/s) it stayed one interval, and stage two's
    staircase crawled at the cap across it (tens of seconds) and put the feed above F62 near
    the circle's end (a PlanningError). Its step now follows the slow move's own feed."""
    import math

    from cnc_emu.planning import get_planner

    m = load_machine("hsc")
    path = Path.from_program(parse_string(SLOW_ARC, "slow_arc.ngc", m), m, smoothing="off")
    prof = get_planner(planner).plan(path, m)  # checks the feed against the programmed one
    at_feed = 2 * math.pi * math.hypot(1.9, 0.2) / (62 / 60)  # the circle at F62: 11.62 s
    assert prof.duration < at_feed + 0.5, (planner, prof.duration, at_feed)


SLOW_ARC = (
    "G21 G90 G64 P0.005\nG0 X0 Y0 Z0\nG1 X5 Y0 Z0 F3446\nG1 X5.2 Y0.3 Z-0.1\n"
    "G17 G2 X5.2 Y0.3 I-1.9 J-0.2 F62\nM2\n"
)
