"""JMEI: corner detection, Algorithm 1 merging, Algorithm 2 peaks, bells under the bound."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_emu.planning.jmei import find_corners, jmei, merge_severe, scan_reachable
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
    ss, vv, aa, jj = prof.sample(tt)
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
