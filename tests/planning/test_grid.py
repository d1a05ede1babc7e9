"""The planning grid: refinement that reuses the derivatives it evaluated, junction caps."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from cnc_emu.config import load_machine
from cnc_emu.gcode import parse_file, parse_string
from cnc_emu.geometry import Path
from cnc_emu.planning.grid import _segment_params, curvature_jump_speed, curvature_jump_speeds

SAMPLES = FsPath(__file__).resolve().parents[2] / "gcode_samples"


def test_refinement_keeps_the_derivatives_of_exactly_its_points() -> None:
    """Each refinement round evaluates only the new midpoints; what it returns is what the
    curve gives at the final points, to the bit."""
    m = load_machine("paper-star")
    path = Path.from_program(parse_file(SAMPLES / "star.ngc", m), m)
    refined = 0
    for seg in path.segments:
        c = seg.curve
        u, d = _segment_params(c, seg.feed, m, 252)
        if d is None:
            continue
        ref = c.derivatives(u, 3)
        assert all(np.array_equal(x, y) for x, y in zip(d, ref))
        assert np.all(np.diff(u) > 0.0)
        refined += len(u) > 253  # more points than the initial ones: refinement took place
    assert refined >= 1


def test_curvature_jump_caps_of_many_junctions_equal_the_single_ones() -> None:
    m = load_machine("default")
    rng = np.random.default_rng(5)
    c_in, c_out = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    c_out[::7] = c_in[::7]  # no jump: no cap
    many = curvature_jump_speeds(c_in, c_out, m)
    single = [curvature_jump_speed(a, b, m) for a, b in zip(c_in, c_out)]
    assert np.array_equal(many, np.asarray(single))
    assert np.isinf(many[0]) and np.all(np.isfinite(many[1:7]))


def test_segments_refined_together_get_what_each_gets_alone() -> None:
    """The window's segments are refined in one batch per round: the same parameters and
    derivatives as refining each segment on its own."""
    from cnc_emu.planning.grid import _segments_params

    m = load_machine("hsc")
    text = "G64 P0.01\nG1 F3000 X0 Y0\n" + "".join(
        f"G1 X{0.4 * k:.3f} Y{3.0 * np.sin(0.3 * k):.4f}\n" for k in range(1, 60)
    )
    path = Path.from_program(parse_string(text, "<wave>", m), m, smoothing="compress")
    curves = [g.curve for g in path.segments]
    feeds = [g.feed for g in path.segments]
    together = _segments_params(curves, feeds, m, 252)
    refined = 0
    for c, f, (u, d) in zip(curves, feeds, together):
        u1, d1 = _segment_params(c, f, m, 252)
        assert np.array_equal(u, u1)
        assert (d is None) == (d1 is None)
        if d is not None:
            assert all(np.array_equal(x, y) for x, y in zip(d, d1))
            refined += 1
    assert refined >= 2


def test_pair_queue_refinement_equals_testing_every_pair(monkeypatch) -> None:
    """Testing only the pairs the last round made gives the grid of testing every pair of
    neighbours in every round: random NURBS, the star and a compressed path, and with a point
    limit per segment that stops the refinement early."""
    from cnc_emu.bench.planning import random_curve
    from cnc_emu.planning import grid as grid_mod

    m = load_machine("paper-star")
    star = Path.from_program(parse_file(SAMPLES / "star.ngc", m), m)
    text = "G64 P0.01\nG1 F3000 X0 Y0\n" + "".join(
        f"G1 X{0.4 * k:.3f} Y{3.0 * np.sin(0.3 * k):.4f}\n" for k in range(1, 60)
    )
    hsc = load_machine("hsc")
    wave = Path.from_program(parse_string(text, "<wave>", hsc), hsc, smoothing="compress")
    cases = [([random_curve(seed)], [m.max_feed], m) for seed in (1, 4)]
    cases.append(([g.curve for g in star.segments], [g.feed for g in star.segments], m))
    cases.append(([g.curve for g in wave.segments], [g.feed for g in wave.segments], hsc))
    for limit in (grid_mod.MAX_POINTS_PER_SEGMENT, 600):
        monkeypatch.setattr(grid_mod, "MAX_POINTS_PER_SEGMENT", limit)
        for curves, feeds, machine in cases:
            fast = grid_mod._segments_params(curves, feeds, machine, 252)
            ref = grid_mod._segments_params_reference(curves, feeds, machine, 252)
            for (u, d), (u_r, d_r) in zip(fast, ref, strict=True):
                assert np.array_equal(u, u_r)
                assert (d is None) == (d_r is None)
                if d is not None:
                    assert all(np.array_equal(x, y) for x, y in zip(d, d_r))


def test_refined_points_lie_at_their_arc_length_from_the_segment_start() -> None:
    """refine_grid integrates each new point's arc length from its left neighbour: the sum
    must equal the length from the segment's start (graded and equal steps, fitted splines and
    blends of a compressed path)."""
    from cnc_emu.planning.grid import build_grid, refine_grid

    m = load_machine("hsc")
    text = "G64 P0.01\nG1 F3000 X0 Y0\n" + "".join(
        f"G1 X{0.4 * k:.3f} Y{3.0 * np.sin(0.3 * k):.4f}\n" for k in range(1, 60)
    )
    path = Path.from_program(parse_string(text, "<wave>", m), m, smoothing="compress")
    grid = build_grid(path, m, 0, len(path.segments) - 1)
    n = grid.size - 1
    split = np.where(np.arange(n) % 3 == 0, 5, 1)
    grading = np.where(np.arange(n) % 2 == 0, np.where(np.arange(n) % 4 == 0, 1, -1), 0)
    fine = refine_grid(path, m, grid, split, grading)
    assert fine.size == grid.size + int(np.sum(split - 1))
    curved = 0
    for k in range(fine.size):
        c = path.segments[int(fine.seg[k])].curve
        if type(c).__name__ == "Line":
            continue
        s_ref = path.s_start[int(fine.seg[k])] + c.arc_length(c.interval[0], float(fine.u[k]))
        assert abs(fine.s[k] - s_ref) <= 1e-9 * max(1.0, s_ref), k
        curved += 1
    assert curved > grid.size // 2
    assert np.all(np.diff(fine.s) > 0.0)


def test_spans_linspace_is_linspace_span_by_span():
    from cnc_emu.planning.grid import _spans_linspace

    rng = np.random.default_rng(8)
    for _ in range(50):
        edges = np.unique(np.concatenate(([0.0, 1.0], rng.uniform(0, 1, int(rng.integers(0, 40))))))
        num = int(rng.integers(2, 30))
        rows = _spans_linspace(edges, num)
        for i in range(len(edges) - 1):
            assert np.array_equal(rows[i], np.linspace(edges[i], edges[i + 1], num))


def _torture(seed: int, moves: int = 40) -> str:
    """Random lines and (helical) arcs in all three planes, joined without blends where a helix
    meets anything (spiral arcs are not blended): every junction a corner with the feed cap."""
    import math

    rng = np.random.default_rng(seed)
    p = np.zeros(3)
    out = ["G21 G90", "G0 X0 Y0 Z0", "F900"]
    planes = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}  # (first, second, helix axis)
    for _ in range(moves):
        kind = rng.choice(["G1", "G2", "G3"], p=[0.3, 0.35, 0.35])
        f = int(rng.integers(200, 1200))
        if kind == "G1":
            e = p + rng.uniform(-6, 6, 3)
            out.append(f"G1 X{e[0]:.6f} Y{e[1]:.6f} Z{e[2]:.6f} F{f}")
        else:
            pl = int(rng.choice([17, 18, 19]))
            a, b, h = planes[pl]
            r, ang = rng.uniform(1.0, 8.0), rng.uniform(0, 2 * math.pi)
            sweep = rng.uniform(0.3, 5.5) * (1 if kind == "G3" else -1)
            c = p.copy()
            c[a] -= r * math.cos(ang)
            c[b] -= r * math.sin(ang)
            e = c.copy()
            e[a] += r * math.cos(ang + sweep)
            e[b] += r * math.sin(ang + sweep)
            e[h] = p[h] + (rng.uniform(-4, 4) if rng.random() < 0.6 else 0.0)
            off = c - p
            words = f"{'IJK'[a]}{off[a]:.6f} {'IJK'[b]}{off[b]:.6f}"
            out.append(f"G{pl} {kind} X{e[0]:.6f} Y{e[1]:.6f} Z{e[2]:.6f} {words} F{f}")
        p = e
    return "\n".join(out) + "\nM2\n"


@pytest.mark.parametrize("planner", ["tfss", "scd"])
@pytest.mark.parametrize("seed", [3, 5])
def test_corner_steps_leave_the_bells_their_jerk(tmp_path, planner, seed) -> None:
    """At a corner without a blend the setpoints' axis velocity steps by v·|Δt_k|, a jerk spike
    that adds to the jerk the bells either side use there: the setpoints (third differences)
    stay within the axis jerk limits. With half of J·T² for the step (the rule before
    STEP_JERK_SHARE) seed 5's TFSS setpoints reached 1.049× the limit."""
    from cnc_emu.controller import run_program

    prog = tmp_path / f"torture{seed}.ngc"
    prog.write_text(_torture(seed))
    m = load_machine("hsc")
    res = run_program(str(prog), m, planner=planner, link="none")
    jerk = np.abs(np.diff(res.setpoints.xyz, 3, axis=0)) / m.period**3
    worst = float(np.max(jerk / np.array(m.axis_array("max_jerk"))))
    print(f"seed {seed} {planner}: worst axis jerk {worst:.4f} of the limit")
    assert worst <= 1.0, (seed, planner, worst)
    assert res.summary["limit_violations"] == 0


def test_chain_rule_kernel_equals_numpy(monkeypatch) -> None:
    """The grid's chain rule, κ and pointwise bound from the numba kernel equal numpy's
    s_derivatives and _point_bound to the bit (straight points, no jerk term, feed caps)."""
    import pytest

    pytest.importorskip("numba")
    from cnc_emu.planning import grid as grid_mod
    from cnc_emu.planning import jit

    m = load_machine("paper-star")
    rng = np.random.default_rng(11)
    n = 3000
    d = [rng.normal(size=(n, 3)) * np.exp(rng.normal(size=(n, 1)) * 3) for _ in range(4)]
    d[2][::7] = 0.0  # straight: no curvature
    d[3][::5] = 0.0
    feed = rng.uniform(10.0, 400.0, n)
    for limits in (True, False):
        monkeypatch.setattr(jit, "HAVE_NUMBA", True)
        fast = grid_mod._chain(d, feed, m, limits, 0.45)
        monkeypatch.setattr(jit, "HAVE_NUMBA", False)
        ref = grid_mod._chain(d, feed, m, limits, 0.45)
        assert all(np.array_equal(x, y) for x, y in zip(fast, ref, strict=True))


@pytest.mark.parametrize("planner", ["tfss", "scd"])
def test_a_curve_with_zero_end_speed_does_not_stop_the_kernels(planner) -> None:
    """A cubic whose first two control points meet has zero parametric speed at its start: the
    chain rule divides by it. The compiled kernels take numpy's float semantics (inf / NaN, as
    their references) instead of numba's ZeroDivisionError, which stopped the plan. (A user
    NURBS like it, `G5 ... I0 J0`, is rejected at its line before planning; this is a curve the
    program did not write.)"""
    from cnc_emu.geometry import PathSegment, SegmentKind
    from cnc_emu.geometry.curves import Nurbs
    from cnc_emu.planning import get_planner

    m = load_machine("hsc")
    pts = [[0, 0, 0], [0, 0, 0], [2.0, 1.0, 0], [3.2, 0.5, 0]]
    c = Nurbs(3, [0, 0, 0, 0, 1, 1, 1, 1], pts)
    path = Path.from_segments([PathSegment(c, SegmentKind.FEED, 20.0, 1)])
    prof = get_planner(planner).plan(path, m)
    assert prof.s[-1] == pytest.approx(path.length, rel=1e-9)
