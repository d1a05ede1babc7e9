"""The feed bounds axis_room measures its room at: the fastest start from a corner, checked by
integrating the motion, and never below a real bell's feed."""

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from cnc_emu.planning.jmei import jmei
from cnc_emu.planning.pipeline import fastest_speed


def _integrated(v0: float, dist: float, am: float, jm: float, dt: float = 2e-6) -> float:
    """Feed after ``dist`` of the jerk-then-acceleration start, by explicit integration."""
    v, a, s = v0, 0.0, 0.0
    while s < dist:
        a = min(a + jm * dt, am)
        v += a * dt
        s += v * dt
    return v


@pytest.mark.parametrize(
    "v0,dist", [(0.0, 0.01), (5.0, 0.3), (12.4, 2.0), (127.4, 8.1), (160.0, 27.4)]
)
def test_fastest_speed_matches_integration(v0: float, dist: float) -> None:
    got = float(fastest_speed(np.array([v0]), np.array([dist]), 2500.0, 50_000.0)[0])
    assert got == pytest.approx(_integrated(v0, dist, 2500.0, 50_000.0), rel=2e-4, abs=1e-3)


@seed(20261222)
@settings(max_examples=40, deadline=None)
@given(
    v1=st.floats(0.0, 200.0),
    v2=st.floats(0.0, 200.0),
    length=st.floats(0.5, 60.0),
    am=st.floats(200.0, 2500.0),
    jm=st.floats(2_000.0, 50_000.0),
)
def test_no_bell_is_faster_than_the_fastest_start(v1, v2, length, am, jm) -> None:
    """A stage-two bell with limits at most (2500, 50000) between two corners stays below the
    fastest start from either corner with those limits."""
    gs = np.linspace(0.0, length, 60)
    gv = np.full(60, 400.0)
    gv[0], gv[-1] = v1, v2
    prof = jmei(gs, gv, am, jm, v_start=v1, merge="scan").profile
    t = np.linspace(0.0, prof.duration, 4000)
    s, v, _, _ = prof.at(t)
    fwd = fastest_speed(np.full(len(s), v[0]), s - s[0], 2500.0, 50_000.0)
    bwd = fastest_speed(np.full(len(s), v[-1]), s[-1] - s, 2500.0, 50_000.0)
    bound = np.minimum(fwd, bwd)
    worst = float(np.max(v - bound))
    assert worst <= 1e-6 * max(1.0, float(np.max(v))), (v1, v2, length, am, jm, worst)


@pytest.mark.parametrize("bounded", [True, False])
def test_span_room_kernel_equals_its_reference(bounded: bool) -> None:
    """axis_room's compiled span room gives the numpy reference's (A_t, J_t) to the bit."""
    from cnc_emu.planning import pipeline

    rng = np.random.default_rng(7)
    n = 400
    s = np.cumsum(rng.uniform(0.01, 0.5, n + 1))
    vv = rng.uniform(1.0, 300.0, n)
    t1 = np.abs(rng.normal(size=(n, 3)))
    t1[rng.random((n, 3)) < 0.1] = 0.0  # axes that do not move there
    c2, c3 = np.abs(rng.normal(size=(n, 3))), np.abs(rng.normal(size=(n, 3)))
    with np.errstate(divide="ignore"):
        inv_t = np.where(t1 > 1e-12, 1.0 / np.maximum(t1, 1e-300), np.inf)
    cuts = np.sort(rng.choice(np.arange(1, n), 30, replace=False))
    lo, hi = np.concatenate(([0], cuts)), np.concatenate((cuts, [n]))
    g = rng.uniform(0.0, 200.0, n + 1)
    peak = np.maximum(np.maximum(g[lo], g[hi]), rng.uniform(0.0, 400.0, len(lo)))
    al, jl = np.array([2375.0, 2375.0, 1900.0]), np.array([47500.0, 47500.0, 38000.0])
    args = (lo, hi, s, vv, t1, c2, c3, inv_t, al, jl, g, peak)
    caps = (2500.0, 50000.0, 2250.0, 27500.0, 2500.0, 50000.0, bounded)
    ref = pipeline.span_room_reference(*args, *caps)
    fast = pipeline.FastStarts.empty(n)
    got = pipeline._ROOM(*args, *caps, *fast)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])
    assert np.all(ref[0] >= 2250.0) and np.all(ref[1] >= 27500.0)
    # the spans split at new corners, some corner feeds lowered: the kernel takes the fastest
    # starts it computed before where the corner and its feed are the same
    cuts2 = np.unique(np.concatenate((cuts, rng.choice(np.arange(1, n), 40, replace=False))))
    lo2, hi2 = np.concatenate(([0], cuts2)), np.concatenate((cuts2, [n]))
    g2 = g.copy()
    g2[rng.choice(np.arange(n + 1), 20, replace=False)] *= 0.9
    peak2 = np.maximum(np.maximum(g2[lo2], g2[hi2]), rng.uniform(0.0, 400.0, len(lo2)))
    args2 = (lo2, hi2, s, vv, t1, c2, c3, inv_t, al, jl, g2, peak2)
    ref2 = pipeline.span_room_reference(*args2, *caps)
    got2 = pipeline._ROOM(*args2, *caps, *fast)
    np.testing.assert_array_equal(got2[0], ref2[0])
    np.testing.assert_array_equal(got2[1], ref2[1])


def _room_case(seed: int):
    rng = np.random.default_rng(seed)
    n = 300
    s = np.cumsum(rng.uniform(0.01, 0.5, n + 1))
    vv = rng.uniform(20.0, 150.0, n)
    t1 = np.abs(rng.normal(size=(n, 3))) / np.sqrt(3.0)
    # curvature and its derivative where the mixed term 3·C_ss·v·a_t takes a good part of the
    # axis jerk (C_ss ~ 0.01 /mm at 150 mm/s and 2,000 mm/s²: ~9,000 of 47,500 mm/s³)
    c2 = np.abs(rng.normal(size=(n, 3))) * rng.uniform(0.002, 0.02)
    c3 = np.abs(rng.normal(size=(n, 3))) * rng.uniform(1e-5, 5e-4)
    inv_t = 1.0 / t1
    cuts = np.sort(rng.choice(np.arange(1, n), 25, replace=False))
    lo, hi = np.concatenate(([0], cuts)), np.concatenate((cuts, [n]))
    g = rng.uniform(0.0, 100.0, n + 1)
    peak = np.maximum(np.maximum(g[lo], g[hi]), rng.uniform(0.0, 150.0, len(lo)))
    al, jl = np.array([2375.0, 2375.0, 1900.0]), np.array([47500.0, 47500.0, 38000.0])
    return (lo, hi, s, vv, t1, c2, c3, inv_t, al, jl, g, peak)


def _transition_times(args: tuple, a: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Each span's transition (a, j) from its lower corner feed to its peak."""
    lo, hi, g, peak = args[0], args[1], args[10], args[11]
    dv = peak - np.minimum(g[lo], g[hi])
    with np.errstate(invalid="ignore"):
        return np.where(dv > a * a / j, a / j + dv / a, 2.0 * np.sqrt(np.maximum(dv, 0.0) / j))


@pytest.mark.parametrize("seed", range(6))
def test_span_room_trades_acceleration_for_jerk(monkeypatch, seed: int) -> None:
    """The acceleration room costs jerk room (3·C_ss·v·a_t): the span's A_t is chosen for the
    fastest transition from its lower corner to its peak, in [ROOM_LOW·room, room]. That
    transition is never slower than with all of the acceleration room, and faster on some spans.
    (The range scales with the room: raising the acceleration limit can make a span's transition
    up to 0.9 % slower in these cases, where the best A_t lies below half the new room.)"""
    from cnc_emu.planning import jit, pipeline

    args = _room_case(seed)
    caps = (2500.0, 50000.0, 2250.0, 27500.0, 2500.0, 50000.0, True)
    a, j = pipeline.span_room_reference(*args, *caps)
    t = _transition_times(args, a, j)
    if jit.HAVE_NUMBA:  # the compiled kernel searches the same way: the same values
        got = pipeline._ROOM(*args, *caps, *pipeline.FastStarts.empty(len(args[3])))
        np.testing.assert_array_equal(got[0], a)
        np.testing.assert_array_equal(got[1], j)
    with monkeypatch.context() as mp:
        mp.setattr(pipeline, "ROOM_TRIALS", 1)  # all of the room, no search
        a0, j0 = pipeline.span_room_reference(*args, *caps)
    t0 = _transition_times(args, a0, j0)
    assert np.all(t <= t0), (seed, np.flatnonzero(t > t0))
    assert np.any(t < t0 * (1 - 1e-3)), seed  # the search changed something here
    assert np.all(a <= a0) and np.all(j >= j0)
