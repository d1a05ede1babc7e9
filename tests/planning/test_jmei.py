"""JMEI: corner detection, Algorithm 1 merging, Algorithm 2 peaks, bells under the bound."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.planning.jmei import (
    find_corners,
    jmei,
    merge_severe,
    relax_staircases,
    scan_reachable,
)
from cnc_emu.planning.scurve import transition_distance

AM, JM = 2000.0, 40000.0


def test_find_corners_minima_plateaus_and_ends() -> None:
    v = np.array([0.0, 5, 9, 4, 4, 4, 8, 10, 10, 7, 9, 0])
    c = find_corners(v)
    assert c.tolist() == [0, 3, 5, 9, 11]  # both ends of the flat minimum 3..5
    # a ripple of 0.1 is not a corner with prominence 0.5
    w = np.array([0.0, 10, 9.9, 10, 5, 10, 0])
    assert find_corners(w, prominence=0.5).tolist() == [0, 4, 6]
    assert find_corners(w).tolist() == [0, 2, 4, 6]


def test_algorithm_1_merges_to_the_minimum_and_reevaluates_backwards() -> None:
    v = np.array([0.0, 200.0, 210.0, 20.0, 300.0])
    d01 = float(transition_distance(0.0, 200.0, AM, JM)) * 1.01
    d12 = float(transition_distance(200.0, 210.0, AM, JM)) * 1.01
    d23 = float(transition_distance(210.0, 20.0, AM, JM)) * 0.5  # severe overlap
    d34 = 1e3
    dist = np.array([d01, d12, d23, d34])
    out, lowered = merge_severe(v, dist, AM, JM, np.zeros(5, dtype=bool))
    # 2 and 3 merge to 20; then (1, 2) is too close for 200 -> 20, so 1 drops to 20 as well
    assert out[2] == out[3] == 20.0
    assert out[1] == 20.0
    assert out[0] == 0.0 and out[4] == 300.0
    assert lowered.tolist() == [False, True, True, False, False]
    # afterwards every pair is reachable (Eq. 26)
    need = transition_distance(out[:-1], out[1:], AM, JM)
    assert np.all(need <= dist * (1 + 1e-12))


def test_bidirectional_scan_lowers_only_to_the_reachable_speed() -> None:
    v = np.array([0.0, 400.0, 10.0])
    dist = np.array([5.0, 5.0])
    out, _ = scan_reachable(v, dist, AM, JM)
    assert 10.0 < out[1] < 400.0
    assert float(transition_distance(out[0], out[1], AM, JM)) <= 5.0 * (1 + 1e-9)
    assert float(transition_distance(out[2], out[1], AM, JM)) <= 5.0 * (1 + 1e-9)


def _bound_case():
    """A bound with a rest start, a sharp dip, a low plateau and a rest end."""
    s = np.linspace(0.0, 200.0, 2001)
    v = np.full_like(s, 150.0)
    v = np.minimum(v, 15.0 + 3.0 * np.abs(s - 60.0))  # sharp corner at s = 60
    v[(s > 110) & (s < 140)] = np.minimum(v[(s > 110) & (s < 140)], 60.0)  # plateau
    v = np.minimum(v, np.sqrt(2 * 1800.0 * s))  # reachable from rest
    v = np.minimum(v, np.sqrt(2 * 1800.0 * (200.0 - s)))
    return s, v


def test_bells_stay_under_the_bound_with_continuous_feed_and_acceleration() -> None:
    s, v = _bound_case()
    res = jmei(s, v, AM, JM)
    prof = res.profile
    prof.validate()
    tt = np.linspace(0.0, prof.duration, 400001)
    ss, vv, aa, jj = prof.at(tt)
    b = np.sqrt(np.interp(ss, s, v * v))  # the bound is linear in v² between grid points
    assert np.max(vv - b) <= 1e-4 * 150.0
    assert np.max(np.abs(aa)) <= AM * (1 + 1e-9)
    assert np.max(np.abs(jj)) <= JM * (1 + 1e-9)
    # acceleration continuous between pieces (bells start and end at a = 0)
    _, _, a_end = prof.end_state_of_piece(np.arange(prof.pieces))
    assert np.max(np.abs(a_end[:-1] - prof.a[1:])) < 1e-6
    # the plateau needed limiting points as corners (beyond the paper)
    assert res.corners_added >= 2
    assert prof.s[-1] == pytest.approx(200.0, abs=1e-9)
    # passes the sharp corner close to its speed (not stopping, not above)
    k = np.argmin(np.abs(ss - 60.0))
    assert 10.0 < vv[k] <= 15.0 * (1 + 1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_vectorized_build_profile_matches_the_span_by_span_reference(seed):
    """Consistent random corners (reachability scan), peaks by Algorithm 2: same pieces, same
    anchors, states equal to round-off."""
    from cnc_emu.planning.jmei import build_profile, build_profile_reference, scan_reachable
    from cnc_emu.planning.scurve import reachable_peak

    rng = np.random.default_rng(seed)
    for trial in range(200):
        n = int(rng.integers(1, 30))
        steps = rng.uniform(0, 5, n) * (rng.random(n) > 0.05)
        s_c = np.concatenate(([0.0], np.cumsum(steps)))
        v_c = rng.uniform(0, 200, n + 1) * (rng.random(n + 1) > 0.2)
        am, jm = 2500.0, 50000.0
        v_c, _ = scan_reachable(v_c, np.diff(s_c), am, jm)
        fm = np.maximum(v_c[:-1], v_c[1:]) * rng.uniform(1, 2, n)
        pk = reachable_peak(v_c[:-1], v_c[1:], np.diff(s_c), fm, am, jm)
        low = rng.random(n) < 0.3  # the staircase's spans cruise low
        ref, ref_anchors = build_profile_reference(s_c, v_c, pk, am, jm, low)
        vec, anchors = build_profile(s_c, v_c, pk, am, jm, low)
        case = f"seed {seed} trial {trial}: s_c={s_c.tolist()} v_c={v_c.tolist()}"
        assert np.array_equal(anchors, ref_anchors), case
        for f in ("t", "s", "v", "a", "j"):
            x, y = getattr(ref, f), getattr(vec, f)
            assert x.shape == y.shape, case
            assert np.allclose(x, y, rtol=1e-12, atol=1e-9), f"{f}: {case}"


def test_a_span_without_a_peak_cruises_at_its_higher_speed() -> None:
    """From a corner at 0.02 mm/s to one at 5 mm/s over 8 mm (no room for a peak above 5): the
    feed makes its one transition at the start and cruises at 5 mm/s, not at 0.02 mm/s (which
    took 500 s on a PCB isolation program); where asked (the staircase), it cruises low."""
    from cnc_emu.planning.jmei import build_profile

    s_c, v_c, pk = np.array([0.0, 8.0]), np.array([0.02, 5.0]), np.array([5.0])
    prof, _ = build_profile(s_c, v_c, pk, AM, JM)
    # the transition (jerk-limited, Δv < A²/J: two jerk phases of √(Δv/J)), then 5 mm/s
    t_tr = 2.0 * np.sqrt((5.0 - 0.02) / JM)
    d_tr = float(transition_distance(0.02, 5.0, AM, JM))
    assert prof.duration == pytest.approx(t_tr + (8.0 - d_tr) / 5.0, rel=1e-9), prof.duration
    back, _ = build_profile(s_c[::-1] * -1 + 8.0, v_c[::-1], pk, AM, JM)  # 5 → 0.02
    assert back.duration == pytest.approx(prof.duration, rel=1e-12)
    low, _ = build_profile(s_c, v_c, pk, AM, JM, np.array([True]))
    assert low.duration > 8.0 / 0.02 * 0.99, low.duration


def test_a_long_line_after_a_near_reversal_is_not_crawled(tmp_path) -> None:
    """Own four-move program: a 173.6° turn (not blended, capped at about 0.017 mm/s) before a
    9 mm line at F300. TFSS took 507 s (the line at 0.017 mm/s) against a 6.9 s stage-one
    bound; SCD 7.2 s."""
    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_string
    from cnc_emu.geometry import Path
    from cnc_emu.planning import get_planner

    text = """G21 G90 G94 G64 P0.02
G0 X36.3274 Y19.8392 Z2
G1 Z-0.07 F120
F300
G1 X27.7052 Y19.8392
G1 X30.9037 Y20.0933
G1 X26.3158 Y16.4330
G1 X32.7690 Y22.8861
G1 X33.2640 Y22.3912
G0 Z5
M2
"""
    m = load_machine("hsc")
    path = Path.from_program(parse_string(text, "near_reversal", m), m, smoothing="compress")
    for name in ("tfss", "tfss-paper", "scd"):
        prof = get_planner(name).plan(path, m)
        bound = prof.stats.get("mttp_time_s")
        # measured 2026-12-22: tfss 7.09 s, scd 7.22 s; stage-one bound 6.87 s
        assert prof.duration < 8.0, (name, prof.duration, bound)


def test_compiled_kernels_equal_the_numpy_references(monkeypatch) -> None:
    """The numba kernels of the corner scan, the reachable peaks and the profile inversion do
    the same float operations as the numpy/Python references: the same results to the bit."""
    pytest.importorskip("numba")
    from cnc_emu.planning import jit
    from cnc_emu.planning import jmei as jm_mod
    from cnc_emu.planning.profile import FeedProfile
    from cnc_emu.planning.scurve import reachable_peak

    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(2, 200))
        vc = rng.uniform(0.0, 300.0, n)
        vc[rng.integers(0, n, n // 5)] = 0.0
        dist = rng.uniform(0.0, 30.0, n - 1) * (rng.uniform(size=n - 1) > 0.05)
        am = rng.uniform(500.0, 3000.0, n - 1)
        jm = rng.uniform(5e3, 6e4, n - 1)
        monkeypatch.setattr(jit, "HAVE_NUMBA", True)
        fast, fast_low = scan_reachable(vc, dist, am, jm)
        peaks = jm_mod._reachable_peaks(vc[:-1], vc[1:], dist, vc[:-1] + 300.0, am, jm)
        monkeypatch.setattr(jit, "HAVE_NUMBA", False)
        ref, ref_low = scan_reachable(vc, dist, am, jm)
        assert np.array_equal(fast, ref) and np.array_equal(fast_low, ref_low)
        assert np.any(fast < vc)  # the scan lowered something: the comparison means something
        ref_peaks = reachable_peak(vc[:-1], vc[1:], dist, vc[:-1] + 300.0, am, jm)
        assert np.array_equal(peaks, ref_peaks)
    # the inversion s → v on a bell profile
    gs = np.linspace(0.0, 100.0, 41)
    gv = 100.0 + 80.0 * np.sin(gs / 7.0)
    gv[0] = gv[-1] = 0.0
    prof: FeedProfile = jmei(gs, gv, AM, JM).profile
    q = np.sort(rng.uniform(0.0, 100.0, 5000))
    monkeypatch.setattr(jit, "HAVE_NUMBA", True)
    fast_v = jm_mod.velocity_at_s(prof, q)
    monkeypatch.setattr(jit, "HAVE_NUMBA", False)
    assert np.array_equal(fast_v, jm_mod.velocity_at_s(prof, q))


def test_the_changed_span_crossing_test_finds_what_testing_every_span_finds(monkeypatch) -> None:
    """After the first round the crossing test probes only the spans that changed (or crossed):
    it must find the same runs, in the same order, as probing every span."""
    from cnc_emu.planning import jmei as jm_mod

    real = jm_mod._changed_crossings
    calls: list[tuple[bool, bool]] = []

    def both(prev, plan, gs, gv, gv_prev, cross, gb=None):
        got = real(prev, plan, gs, gv, gv_prev, cross, gb)
        assert got == real(None, plan, gs, gv, gv_prev, cross, gb)
        calls.append((prev is not None, bool(got)))
        return got

    monkeypatch.setattr(jm_mod, "_changed_crossings", both)
    rng = np.random.default_rng(3)
    for _ in range(6):
        gs = np.sort(rng.uniform(0.0, 300.0, 600))
        gv = 160.0 + 60.0 * np.sin(gs / rng.uniform(3.0, 9.0)) + 30.0 * np.sin(gs / 1.1)
        gv = np.minimum(gv, rng.uniform(120.0, 200.0))  # curvature-limited plateaus
        gv[0] = gv[-1] = 0.0
        for merge in ("scan", "paper"):
            jmei(gs, gv, AM, JM, merge=merge)
    # rounds after the first that still found crossings: the restricted test was exercised
    assert sum(p and g for p, g in calls) >= 3


def _dip_bound(dip: float) -> tuple[np.ndarray, np.ndarray]:
    """Deep minima (5 mm/s) at 0 and 20 mm, a bound of 100 mm/s between, dipping to ``dip``
    at 2 mm."""
    s = np.linspace(0.0, 20.0, 2001)
    v = np.minimum(100.0, 5.0 + 60.0 * np.minimum(s, 20.0 - s))
    v = np.minimum(v, dip + 40.0 * np.abs(s - 2.0))
    return s, v


@pytest.mark.parametrize("dip", [95.0, 90.0, 70.0, 30.0])
def test_a_shallow_dip_the_feed_cannot_reach_is_passed_not_stopped_at(monkeypatch, dip) -> None:
    import cnc_emu.planning.jmei as J

    s, v = _dip_bound(dip)
    k = int(np.argmin(np.abs(s - 2.0)))
    assert k in set(find_corners(v).tolist())
    kept = J.passed_corners(s, v, set(find_corners(v).tolist()), {0, len(s) - 1}, AM, JM)
    reach = float(scan_reachable(v[[0, k]], np.array([2.0]), AM, JM)[0][1])
    # from 5 mm/s at 0 the feed reaches ~53 mm/s at 2 mm with a = 0 there
    assert (k in kept) == (reach >= J.PASSED_SHARE * dip), (dip, reach, sorted(kept))
    res = jmei(s, v, AM, JM, merge="scan", pass_dips=True)
    old = jmei(s, v, AM, JM, merge="scan")  # every minimum a corner (SCD's stage two)
    monkeypatch.setattr(J, "PASSED_SHARE", 0.0)
    assert jmei(s, v, AM, JM, merge="scan", pass_dips=True).profile.duration == pytest.approx(
        old.profile.duration, rel=1e-12
    )
    for r in (res, old):
        prof = r.profile
        prof.validate()
        tt = np.linspace(0.0, prof.duration, 200001)
        ss, vv, aa, jj = prof.at(tt)
        b = np.sqrt(np.interp(ss, s, v * v))
        assert np.max(vv - b) <= 1e-4 * 100.0, dip
        assert np.max(np.abs(aa)) <= AM * (1 + 1e-9) and np.max(np.abs(jj)) <= JM * (1 + 1e-9)
        assert prof.s[-1] == pytest.approx(20.0, abs=1e-9)
    if k in kept:
        assert res.profile.duration == pytest.approx(old.profile.duration, rel=1e-12)
    else:  # passing the dip is faster than stopping to accelerate at it
        assert res.profile.duration < old.profile.duration * (1 - 1e-3), dip


@pytest.mark.parametrize("numba", [True, False])
def test_a_span_that_cannot_cruise_at_rest_peaks_under_its_bound(monkeypatch, numba) -> None:
    """A staircase span (cruising at its lower corner) from 1.03 mm/s to rest cannot cruise at
    0: it gets a bell with a tiny peak. That peak was 4× the higher corner + 1 mm/s whatever the
    bound (3.2 mm/s on an arc at F62 where the bound was the feed, 1.03 mm/s: a PlanningError);
    it is now at most the smallest bound over the span, and the span cruises at its higher
    corner where that is all the bound leaves."""
    from cnc_emu.planning import jit
    from cnc_emu.planning.jmei import _build_spans

    monkeypatch.setattr(jit, "HAVE_NUMBA", numba)
    s_c = np.array([0.0, 0.076, 0.152])
    for v_c, floor in (([1.0333, 0.0, 0.0], [1.0333, 1.0333]), ([0.0, 0.0, 0.5], [0.8, 0.8])):
        v_c = np.array(v_c)
        prof, _, _, _ = _build_spans(
            s_c, v_c, np.maximum(v_c[:-1], v_c[1:]), AM, JM, np.array([True, True]),
            np.array(floor),
        )  # fmt: skip
        prof.validate()
        t = np.linspace(0.0, prof.duration, 20001)
        s, v, _, _ = prof.at(t)
        assert s[-1] == pytest.approx(0.152, abs=1e-9)
        bound = np.where(s <= 0.076, floor[0], floor[1])
        assert np.max(v - bound) <= 1e-9, (v_c, float(np.max(v)))


def _wave_bound() -> tuple[np.ndarray, np.ndarray]:
    """A chord-error-like bound: 70 ↔ 122 mm/s in waves 64 mm long (a gently curved stretch
    whose bound rises far more slowly than a bell with the full jerk)."""
    s = np.linspace(0.0, 128.0, 1601)
    return s, 96.0 - 26.0 * np.cos(2.0 * np.pi * s / 64.0)


@pytest.mark.parametrize("numba", [True, False])
def test_a_slowly_rising_bound_is_followed_by_one_gentle_bell_not_a_staircase(
    monkeypatch, numba
) -> None:
    """Where the bound rises slowly, the crossing loop leaves a staircase (a = 0 at every step)
    far below it; ``relax_staircases`` puts one bell with a lower jerk there instead, between
    the same corners, under the bound and within the limits."""
    from cnc_emu.planning import jit

    monkeypatch.setattr(jit, "HAVE_NUMBA", numba and jit.HAVE_NUMBA)
    s, v = _wave_bound()
    am, jm = 2250.0, 27500.0
    stairs = jmei(s, v, am, jm, v_start=70.0, merge="scan", pass_dips=True)
    anchors = np.searchsorted(s, stairs.found_s)  # the bound's own corners, not the steps
    res = relax_staircases(stairs, s, v, anchors, am, jm)
    assert stairs.corners_added >= 20  # the staircase this replaces
    ideal = float(np.sum(np.diff(s) / (0.5 * (v[1:] + v[:-1]))))  # riding the bound itself
    # measured: staircase 1.6067 s, one gentle bell per wave 1.4311 s, the bound itself 1.3851 s
    assert res.profile.duration < stairs.profile.duration * 0.95, (res, stairs)
    assert res.profile.duration < ideal * 1.04, (res.profile.duration, ideal)
    prof = res.profile
    prof.validate()
    tt = np.linspace(0.0, prof.duration, 400001)
    ss, vv, aa, jj = prof.at(tt)
    assert np.max(vv - np.interp(ss, s, v)) <= 2 * 5e-5 * 122.0
    assert np.max(np.abs(aa)) <= am * (1 + 1e-9) and np.max(np.abs(jj)) <= jm * (1 + 1e-9)
    # integrate the profile numerically: it ends where the bound ends, at the same corner feed
    assert float(np.sum(0.5 * (vv[1:] + vv[:-1]) * np.diff(tt))) == pytest.approx(128.0, rel=1e-6)
    assert prof.v[-1] == pytest.approx(stairs.profile.v[-1], abs=1e-9)
    assert set(np.round(res.corner_s, 9)) <= set(np.round(stairs.corner_s, 9))
    ci = np.searchsorted(prof.t, prof.t[res.corner_piece])
    assert np.allclose(prof.v[ci], res.corner_v) and np.allclose(prof.s[ci], res.corner_s)
