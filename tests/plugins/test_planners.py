"""The built-in planners, checked through the independent verifier (cnc_emu.planning.verify)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planner_cases import mixed_program, random_nurbs, zigzag

from cnc_emu.config import load_machine
from cnc_emu.geometry import Path, PathSegment, SegmentKind
from cnc_emu.planning import get_planner
from cnc_emu.planning.base import join_chunks
from cnc_emu.planning.pipeline import tangential_limits
from cnc_emu.planning.verify import check_profile
from cnc_emu.samples.curves import pentagram_path, trochoid

STAR = load_machine("paper-star")


@pytest.fixture(scope="module")
def star_plans():
    path = pentagram_path()
    return path, {name: get_planner(name).plan(path, STAR) for name in ("tfss", "scd", "cte")}


def _assert_within_limits(prof, path, machine, *, bound: bool, exact: bool = False) -> None:
    """``exact``: the planner uses the exact axis room of each span (TFSS), so its tangential
    limits are the machine's own; otherwise the derated shares of the smallest axis limits."""
    chk = check_profile(prof, path, machine.period)
    am, jm = (machine.max_accel, machine.max_jerk) if exact else tangential_limits(machine)
    acc_r, jerk_r = chk.axis_ratios(machine)
    assert chk.feed_ratio <= 1.0 + 1e-9
    assert chk.tangential_accel <= am * (1 + 1e-3)
    assert chk.tangential_jerk <= jm * (1 + 1e-2)
    assert acc_r <= 1.0, f"axis acceleration {acc_r:.4f} x limit"
    assert jerk_r <= 1.0, f"axis jerk {jerk_r:.4f} x limit"
    assert chk.chord_error <= machine.chord_tolerance
    assert chk.end_feed < 1e-6
    if bound:
        assert chk.bound_excess <= 1e-4 * float(np.max(prof.v)), chk.bound_excess


def test_star_machining_time_order(star_plans) -> None:
    """The paper's Table 1 ordering: CTE < TFSS < SCD."""
    _, plans = star_plans
    t = {k: p.duration for k, p in plans.items()}
    assert t["cte"] < t["tfss"] < t["scd"], t
    # stage one is a lower bound of the jerk-limited result
    assert plans["tfss"].stats["mttp_time_s"] <= t["tfss"]


def test_star_tfss_and_scd_respect_axis_limits(star_plans) -> None:
    path, plans = star_plans
    _assert_within_limits(plans["tfss"], path, STAR, bound=True, exact=True)
    _assert_within_limits(plans["scd"], path, STAR, bound=True)


def test_star_cte_breaks_jerk_and_chord(star_plans) -> None:
    path, plans = star_plans
    chk = check_profile(plans["cte"], path, STAR.period)
    _, jerk_r = chk.axis_ratios(STAR)
    assert jerk_r > 2.0
    assert chk.chord_error > STAR.chord_tolerance
    # but its LP keeps feed and (at the grid points) the axis acceleration
    assert chk.feed_ratio <= 1.0 + 1e-9


def test_tfss_lp_stage_one_agrees_with_reach() -> None:
    path = pentagram_path()
    reach = get_planner("tfss").plan(path, STAR)
    lp = get_planner("tfss", mttp="lp").plan(path, STAR)
    # HiGHS on the same discretization: the same optimum (measured: equal to the last digit)
    assert lp.stats["mttp_time_s"] == pytest.approx(reach.stats["mttp_time_s"], rel=1e-9)
    assert lp.duration == pytest.approx(reach.duration, rel=1e-9)
    # the paper's RBF transcription on the planner's grid is a different discretization: a valid
    # plan whose stage one is never faster than the exact optimum, within 1 % of it (measured
    # 0.21 % slower)
    rbf = get_planner("tfss", mttp="lp-rbf").plan(path, STAR)
    _assert_within_limits(rbf, path, STAR, bound=True, exact=True)
    ratio = rbf.stats["mttp_time_s"] / reach.stats["mttp_time_s"]
    assert 1.0 - 1e-9 <= ratio <= 1.01, ratio


@settings(derandomize=True, max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    degree=st.integers(2, 5),
    extra=st.integers(1, 6),
    planar=st.booleans(),
    feed_share=st.floats(0.1, 1.0),
    machine=st.sampled_from(["paper-star", "default", "paper-fan"]),
)
def test_tfss_random_nurbs_within_limits(seed, degree, extra, planar, feed_share, machine):
    m = load_machine(machine)
    curve = random_nurbs(seed, degree, degree + 1 + extra, planar)
    path = Path.from_segments([PathSegment(curve, SegmentKind.FEED, feed_share * m.max_feed, 1)])
    prof = get_planner("tfss").plan(path, m)
    _assert_within_limits(prof, path, m, bound=True, exact=True)
    assert prof.stats["mttp_time_s"] <= prof.duration * (1 + 1e-9)


@settings(derandomize=True, max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000), degree=st.integers(2, 4), extra=st.integers(1, 5))
def test_scd_random_nurbs_within_limits(seed, degree, extra):
    m = load_machine("default")
    curve = random_nurbs(seed, degree, degree + 1 + extra, True)
    path = Path.from_segments([PathSegment(curve, SegmentKind.FEED, 150.0, 1)])
    _assert_within_limits(get_planner("scd").plan(path, m), path, m, bound=True)


@pytest.mark.parametrize("name", ["tfss", "scd", "constant", "cte"])
def test_mixed_program_stops_dwells_and_rapids(name: str) -> None:
    m = load_machine("default")
    path = mixed_program(dwell=0.25)
    prof = get_planner(name).plan(path, m)
    tt = np.linspace(0.0, prof.duration, 200001)
    s, v, _, _ = prof.at(tt)
    for i, j in enumerate(path.junctions):
        sj = path.s_start[i + 1]
        if j.stop:
            # a piece boundary sits on the stop, at rest
            k = np.flatnonzero(np.abs(prof.s - sj) < 1e-9)
            assert len(k) and np.min(prof.v[k]) < 1e-9, (i, sj)
    # the dwell is a stretch at rest of its duration at the end of segment 2
    s_d = path.s_start[3]
    at_rest = tt[(np.abs(s - s_d) < 1e-12) & (v < 1e-9)]
    assert at_rest.max() - at_rest.min() >= 0.25 - 1e-3
    # the long rapid reaches its feed (150 mm/s) and never exceeds it
    on_rapid = (s > path.s_start[5]) & (s < path.s_start[6])
    assert np.max(v[on_rapid]) == pytest.approx(150.0, rel=1e-6)
    if name in ("tfss", "scd"):
        _assert_within_limits(prof, path, m, bound=False, exact=name == "tfss")
        # the tangent line-arc join keeps speed
        k = np.argmin(np.abs(s - path.s_start[1]))
        assert v[k] > 1.0


def test_windowed_plan_equals_whole_program() -> None:
    m = load_machine("default")
    path = zigzag(120)
    windowed = get_planner("tfss").plan(path, m)
    assert windowed.stats["windows"] > 3
    whole = get_planner("tfss", window_factor=1e9).plan(path, m)
    assert whole.stats["windows"] == 1
    assert windowed.duration == pytest.approx(whole.duration, rel=1e-9)
    grid = np.linspace(0.0, path.length, 4000)
    sw, vw = windowed.at(np.linspace(0, windowed.duration, 100000))[:2]
    sh, vh = whole.at(np.linspace(0, whole.duration, 100000))[:2]
    assert np.max(np.abs(np.interp(grid, sw, vw) - np.interp(grid, sh, vh))) < 1e-6


def test_plan_iter_chunks_join_to_the_plan() -> None:
    m = load_machine("default")
    path = zigzag(100)
    planner = get_planner("tfss")
    chunks = list(planner.plan_iter(path, m))
    assert len(chunks) > 2
    for a, b in zip(chunks, chunks[1:]):
        assert b.t[0] == pytest.approx(a.t[-1], abs=1e-12)
        assert b.s[0] == pytest.approx(a.s[-1], abs=1e-9)
        assert b.v[0] == pytest.approx(a.v[-1], abs=1e-9)
    joined = join_chunks(chunks)
    whole = planner.plan(path, m)
    assert joined.duration == pytest.approx(whole.duration, rel=1e-12)
    assert chunks[-1].s[-1] == pytest.approx(path.length)


def test_first_chunk_work_independent_of_program_length(monkeypatch) -> None:
    """The first chunk needs the first window only: the same grid points are built before it for
    a 200- and a 20,000-segment program (the wall time is `cnc-emu bench`'s figure)."""
    import cnc_emu.planning.pipeline as pipeline

    built: list[int] = []
    real = pipeline.build_grid

    def counting(*args, **kwargs):
        grid = real(*args, **kwargs)
        built.append(grid.size)
        return grid

    monkeypatch.setattr(pipeline, "build_grid", counting)
    m = load_machine("default")
    work = []
    for path in (zigzag(200), zigzag(20000)):
        built.clear()
        first = next(get_planner("tfss").plan_iter(path, m))
        assert first.s[-1] < 100.0
        work.append(sum(built))
    assert work[0] > 0 and work[0] == work[1], work


@pytest.mark.parametrize("name", ["tfss", "scd", "cte"])
def test_planners_are_deterministic(name: str) -> None:
    path = pentagram_path()
    a = get_planner(name).plan(path, STAR)
    b = get_planner(name).plan(path, STAR)
    for field in ("t", "s", "v", "a", "j"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_tangential_jerk_mode_bounds_only_the_tangential_jerk():
    """[planning] jerk = "tangential" (the paper's setting): |j_t| ≤ machine.max_jerk and the
    axis jerk is not bounded (the fan then breaks it, and the verifier reports it)."""
    from pathlib import Path as FsPath

    from cnc_emu.config import with_overrides
    from cnc_emu.controller import load_path, run_program
    from cnc_emu.planning.verify import check_profile as measure

    fan = FsPath(__file__).resolve().parents[2] / "gcode_samples" / "fan.ngc"
    axis = load_machine("paper-fan")
    tang = with_overrides(axis, {"planning.jerk": "tangential"})
    path = load_path(fan, axis)
    for name in ("tfss", "scd"):
        p_axis = get_planner(name).plan(path, axis)
        p_tang = get_planner(name).plan(path, tang)
        chk = measure(p_tang, path, tang.period)
        assert chk.tangential_jerk <= tang.max_jerk * 1.01, name
        assert chk.axis_accel.max() <= max(tang.axis_array("max_accel")) * 1.001, name
        assert p_tang.duration < 0.8 * p_axis.duration, name  # the axis jerk no longer binds
    r = run_program(path, tang, planner="tfss", metrics=False)
    assert r.summary["limit_violations_axis_jerk"] > 0  # reported, not bounded
    assert r.summary["limit_violations_axis_accel"] == 0


@pytest.mark.parametrize("seed", [None, 1, 2, 3])
def test_tfss_is_not_slower_than_scd_on_gently_curved_chord_limited_curves(seed) -> None:
    """With δ = 0.1 µm (``paper-star``) the chord-error bound along a gently curved trochoid
    rises far more slowly than a bell with the full jerk: TFSS's staircase of limiting points
    used to make it slower than SCD (hypotrochoid 15/12/5: TFSS 4.458 s, SCD 4.374 s; now
    4.157 s). Seeded trochoids beside it."""
    if seed is None:
        a, b, k = 15.0, 12.0, 5
    else:
        rng = np.random.default_rng(seed)
        a, b, k = float(rng.uniform(10, 25)), float(rng.uniform(2, 9)), int(rng.integers(3, 7))
    m = load_machine("paper-star")
    path = Path.from_segments([PathSegment(trochoid(a, b, k), SegmentKind.FEED, 500.0, 1)])
    tfss = get_planner("tfss").plan(path, m).duration
    scd = get_planner("scd").plan(path, m).duration
    print(f"trochoid a={a:.4f} b={b:.4f} k={k}: tfss {tfss:.4f} s, scd {scd:.4f} s")
    assert tfss <= scd * (1 + 1e-9), (a, b, k, tfss, scd)
