"""Stage two's compiled crossing loop against the Python loop (its reference).

With numba, ``jmei(merge="scan")`` runs its whole crossing loop (corner plans, crossing tests,
limiting points, staircase) in one kernel; without it, the Python loop with the numpy kernels
runs. Both do the same float operations: the same plan to the bit.
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from cnc_emu.planning import jmei as jm_mod
from cnc_emu.planning.jmei import JmeiResult, jmei

STAR = FsPath(__file__).resolve().parents[2] / "gcode_samples" / "star.ngc"
AM, JM = 2000.0, 20000.0


def _same(a: JmeiResult, b: JmeiResult) -> None:
    for name in ("t", "s", "v", "a", "j"):
        assert np.array_equal(getattr(a.profile, name), getattr(b.profile, name)), name
    for name in ("corner_s", "corner_v", "corner_piece", "found_s", "merged_s"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.corners, a.corners_merged, a.corners_added) == (
        b.corners,
        b.corners_merged,
        b.corners_added,
    )


def _both(monkeypatch, *args, **kw) -> tuple[JmeiResult, JmeiResult, list[str]]:
    """(compiled, reference) results and the kernels the compiled run called."""
    from cnc_emu.planning import jit

    used: list[str] = []
    real = jm_mod._fused

    def spy(name: str):
        used.append(name)
        return real(name)

    monkeypatch.setattr(jm_mod, "_fused", spy)
    monkeypatch.setattr(jit, "HAVE_NUMBA", True)
    fast = jmei(*args, **kw)
    monkeypatch.setattr(jit, "HAVE_NUMBA", False)
    ref = jmei(*args, **kw)
    monkeypatch.setattr(jit, "HAVE_NUMBA", True)
    return fast, ref, used


def _spy_staircase(monkeypatch) -> list[int]:
    """The number of points of each staircase ``jmei`` makes, as it makes them."""
    stairs: list[int] = []
    real = jm_mod._staircase

    def spy(*args, **kw):
        out = real(*args, **kw)
        stairs.append(len(out))
        return out

    monkeypatch.setattr(jm_mod, "_staircase", spy)
    return stairs


def test_compiled_loop_equals_the_python_loop(monkeypatch) -> None:
    """Random bounds with curvature-limited plateaus (crossings, limiting points, long runs and
    the staircase), with a committed start feed or without: the same plan and counts."""
    pytest.importorskip("numba")
    stairs = _spy_staircase(monkeypatch)
    added = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        gs = np.sort(rng.uniform(0.0, 300.0, 600))
        gv = 160.0 + 60.0 * np.sin(gs / rng.uniform(3.0, 9.0)) + 30.0 * np.sin(gs / 1.1)
        gv = np.minimum(gv, rng.uniform(120.0, 200.0))
        gv[0] = gv[-1] = 0.0
        v_start = None if seed % 2 else 40.0
        fast, ref, used = _both(monkeypatch, gs, gv, AM, JM, merge="scan", v_start=v_start)
        assert "_loop_kernel" in used
        _same(fast, ref)
        added += ref.corners_added
    assert added > 0 and stairs  # the reference added limiting points and made a staircase


def test_compiled_tfss_plan_equals_the_reference(monkeypatch) -> None:
    """TFSS on a random NURBS whose stage two makes a staircase (about 7 rounds per call,
    three axis-check rounds): the same plan to the bit."""
    pytest.importorskip("numba")
    from cnc_emu.bench.planning import random_curve
    from cnc_emu.config import load_machine
    from cnc_emu.geometry import Path, PathSegment, SegmentKind
    from cnc_emu.planning import get_planner, jit

    machine = load_machine("paper-star")
    seg = PathSegment(random_curve(4), SegmentKind.FEED, machine.max_feed, 1)
    path = Path.from_segments([seg])
    profs = []
    for compiled in (True, False):
        monkeypatch.setattr(jit, "HAVE_NUMBA", compiled)
        profs.append(get_planner("tfss").plan(path, machine))
    for name in ("t", "s", "v", "a", "j"):
        assert np.array_equal(getattr(profs[0], name), getattr(profs[1], name)), name
    assert profs[0].stats["corners_added"] > 50


def test_the_staircase_is_tested_against_the_bound_it_lowered(monkeypatch) -> None:
    """The staircase lowers the bound around a crossing; its spans stay under the bound it
    lowered, not under the lowered one (between two of its points the feed reaches the higher
    one's lowered speed). Tested against the lowered bound, its own last step crossed and the
    staircase moved on one grid point per round (random NURBS 4: about 20 rounds per call);
    now each stage-two call of that plan makes one staircase."""
    from cnc_emu.bench.planning import random_curve
    from cnc_emu.config import load_machine
    from cnc_emu.geometry import Path, PathSegment, SegmentKind
    from cnc_emu.planning import get_planner, jit

    calls: list[int] = []
    real_jmei = jm_mod.jmei

    def count(*args, **kw):
        calls.append(1)
        return real_jmei(*args, **kw)

    from cnc_emu.planning import pipeline

    stairs = _spy_staircase(monkeypatch)
    monkeypatch.setattr(pipeline, "jmei", count)
    monkeypatch.setattr(jit, "HAVE_NUMBA", False)
    machine = load_machine("paper-star")
    seg = PathSegment(random_curve(4), SegmentKind.FEED, machine.max_feed, 1)
    get_planner("tfss").plan(Path.from_segments([seg]), machine)
    assert stairs and len(stairs) <= len(calls)


def test_compiled_loop_with_axis_room_equals_the_python_loop(monkeypatch) -> None:
    """The star's first window with the exact axis room (span limits from the geometry, called
    from the compiled loop) and with lowered caps: the compiled loop gives the Python plan."""
    pytest.importorskip("numba")
    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_file
    from cnc_emu.geometry import Path
    from cnc_emu.planning import get_planner, pipeline
    from cnc_emu.planning.grid import build_grid

    machine = load_machine("paper-star")
    path = Path.from_program(parse_file(STAR, machine), machine)
    grid = build_grid(path, machine, 0, len(path.segments) - 1)
    planner = get_planner("tfss")
    so = planner.stage_one().bound(grid, machine, 0.0, grid.vmax)
    am, jm = pipeline.tangential_limits(machine, planner.shares)
    added = 0
    for cap in (1.0, 0.93):
        v = so.v * cap
        room = pipeline.axis_room(grid, v, machine, planner.shares)
        fast, ref, used = _both(monkeypatch, grid.s, v, am, jm, merge="scan", span_limits=room)
        assert "_loop_kernel" in used
        _same(fast, ref)
        added += ref.corners_added
    assert added > 0


def test_axis_room_limits_in_the_kernel_equal_the_closure() -> None:
    """The compiled loop computes axis_room's span limits itself (from the closure's cache and
    arrays): the same values as the closure, for corner sets that grow and change (cache hits
    and misses), on the bound the staircase lowers too."""
    pytest.importorskip("numba")
    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_file
    from cnc_emu.geometry import Path
    from cnc_emu.planning import get_planner, pipeline
    from cnc_emu.planning.grid import build_grid

    machine = load_machine("paper-star")
    path = Path.from_program(parse_file(STAR, machine), machine)
    grid = build_grid(path, machine, 0, len(path.segments) - 1)
    planner = get_planner("tfss")
    v = planner.stage_one().bound(grid, machine, 0.0, grid.vmax).v
    closure = pipeline.axis_room(grid, v, machine, planner.shares)
    fresh = pipeline.axis_room(grid, v, machine, planner.shares)  # its own cache
    kernel = jm_mod._fused("_room_limits")
    rng = np.random.default_rng(3)
    n = grid.size
    corners = {0, n - 1}
    gv = v.copy()
    for _ in range(12):
        corners |= set(rng.integers(1, n - 1, 6).tolist())
        ci = np.asarray(sorted(corners), dtype=np.int64)
        a_ref, j_ref = closure(ci, gv)
        a_k, j_k = kernel(ci, gv, fresh.room)
        assert np.array_equal(a_ref, a_k) and np.array_equal(j_ref, j_k)
        gv[rng.integers(1, n - 1, 20)] *= 0.97  # a lowered bound (the cache keeps its spans)


def test_peak_paths_give_the_batch_bisection(monkeypatch) -> None:
    """The compiled plan's peaks from the per-span bisection paths (taken over from the last
    plan) equal the batch kernel's, whatever spans are batched together."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(2)
    path_k = jm_mod._fused("_peak_path")
    peaks_k = jm_mod._fused("_peak_kernel")
    for _ in range(20):
        n = int(rng.integers(1, 60))
        v1, v2 = rng.uniform(0.0, 300.0, n), rng.uniform(0.0, 300.0, n)
        dist = rng.uniform(0.0, 30.0, n)
        vmax = np.maximum(v1, v2) + rng.uniform(0.0, 400.0, n)
        am, jm = rng.uniform(500.0, 3000.0, n), rng.uniform(5e3, 6e4, n)
        paths, done = np.empty((n, 65)), np.empty((n, 65), dtype=bool)
        ok = np.array(
            [path_k(v1[i], v2[i], dist[i], vmax[i], am[i], jm[i], paths[i], done[i]) for i in
             range(n)]
        )  # fmt: skip
        steps = next((k for k in range(1, 65) if np.all(done[:, k])), 64)
        hi = np.maximum(vmax, np.maximum(v1, v2))
        assert np.array_equal(
            np.where(ok, hi, paths[:, steps]), peaks_k(v1, v2, dist, vmax, am, jm)
        )


def test_compiled_search_and_stable_order_equal_numpy() -> None:
    """The kernels' binary search and stable order give numpy's searchsorted and stable
    argsort (ties and nearly sorted input included)."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(9)
    bisect = jm_mod._fused("_bisect")
    order = jm_mod._fused("_stable_order")
    for _ in range(20):
        a = np.sort(np.round(rng.uniform(0.0, 10.0, int(rng.integers(1, 50))), 1))
        for x in np.concatenate((a[:5], rng.uniform(-1.0, 11.0, 10))):
            for right in (False, True):
                side = "right" if right else "left"
                assert bisect(a, float(x), right) == np.searchsorted(a, x, side=side)
        s = np.sort(rng.uniform(0.0, 10.0, 200))
        swap = rng.integers(0, 199, 10)
        s[swap], s[swap + 1] = s[swap + 1], s[swap].copy()  # a few steps reversed
        s[rng.integers(0, 200, 20)] = s[0]  # ties
        assert np.array_equal(order(s), np.argsort(s, kind="stable"))


def test_compiled_gentle_bell_search_equals_the_python_search(monkeypatch) -> None:
    """``_gentlest_bell`` on random slowly varying bounds between two corners (none fits, the
    span's own jerk fits, or a halved one): the kernel finds the same bell, to the bit."""
    pytest.importorskip("numba")
    from cnc_emu.planning import jit

    kinds = {"none": 0, "full": 0, "gentler": 0}
    for seed in range(40):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(8, 120))
        gs = np.cumsum(rng.uniform(0.05, 1.0, n))
        base = rng.uniform(40.0, 160.0)
        gb = base + rng.uniform(5.0, 60.0) * np.sin(np.linspace(0, rng.uniform(0.5, 3.0), n))
        gb = np.maximum(gb + rng.normal(0.0, rng.uniform(0.0, 2.0), n), 5.0)
        v0 = float(min(gb[0], gb[-1]) * rng.uniform(0.3, 1.0))
        v1 = float(min(gb[0], gb[-1]) * rng.uniform(0.3, 1.0))
        am, jm = float(rng.uniform(500.0, 3000.0)), float(rng.uniform(5e3, 1e5))
        got = []
        for compiled in (True, False):
            monkeypatch.setattr(jit, "HAVE_NUMBA", compiled)
            got.append(jm_mod._gentlest_bell(gs, gb, 0, n - 1, v0, v1, am, jm))
        fast, ref = got
        assert (fast is None) == (ref is None), seed
        if ref is None:
            kinds["none"] += 1
            continue
        for name in ("t", "s", "v", "a", "j"):
            assert np.array_equal(getattr(fast, name), getattr(ref, name)), (seed, name)
        kinds["full" if np.max(np.abs(ref.j)) == jm else "gentler"] += 1
    assert all(kinds.values()), kinds  # every outcome of the search was compared
