"""7-phase transitions and bells against numerical integration and ruckig."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cnc_emu.planning.scurve import (
    bell_duration,
    bell_pieces,
    integrate_pieces,
    reachable_peak,
    transition_distance,
    transition_pieces,
    transition_time,
)

AM, JM = 2500.0, 50000.0


def _sampled(v0: float, dt: np.ndarray, j: np.ndarray, n: int = 200000):
    """Brute-force integration of the jerk sequence (independent of integrate_pieces)."""
    t_end = float(np.sum(dt))
    h = t_end / n
    edges = np.cumsum(dt)
    tt = (np.arange(n) + 0.5) * h
    jj = j[np.minimum(np.searchsorted(edges, tt), len(j) - 1)]
    a = np.concatenate(([0.0], np.cumsum(jj) * h))
    v = v0 + np.concatenate(([0.0], np.cumsum(0.5 * (a[1:] + a[:-1])) * h))
    d = float(np.sum(0.5 * (v[1:] + v[:-1])) * h)
    return d, v, a


@pytest.mark.parametrize("v1,v2", [(0.0, 400.0), (300.0, 10.0), (100.0, 105.0), (20.0, 0.0)])
def test_transition_matches_integration(v1: float, v2: float) -> None:
    p = transition_pieces(v1, v2, AM, JM)
    d, v, a = _sampled(v1, p.dt, p.j)
    scale = max(1.0, v1, v2)
    assert v[-1] == pytest.approx(v2, abs=1e-4 * scale)
    assert abs(a[-1]) < 1e-3 * AM
    assert np.max(np.abs(a)) <= AM * (1 + 1e-5)
    assert d == pytest.approx(float(transition_distance(v1, v2, AM, JM)), rel=1e-5)
    assert float(np.sum(p.dt)) == pytest.approx(float(transition_time(v1, v2, AM, JM)))
    # Fig. 2b: two substages and a peak below A_m when |V1 − V2| ≤ A_m²/J_m
    if abs(v2 - v1) <= AM * AM / JM:
        assert len(p.dt) == 2
        assert np.max(np.abs(a)) == pytest.approx(np.sqrt(abs(v2 - v1) * JM), rel=1e-3)


def test_bell_covers_distance_and_ends_at_rest_acceleration() -> None:
    vp = float(reachable_peak(50.0, 20.0, 40.0, 500.0, AM, JM))
    p = bell_pieces(50.0, 20.0, vp, 40.0, AM, JM)
    s, v, a = integrate_pieces(0.0, 50.0, 0.0, p.dt, p.j)
    assert s[-1] == pytest.approx(40.0, rel=1e-12)
    assert v[-1] == pytest.approx(20.0, abs=1e-9)
    assert abs(a[-1]) < 1e-9
    # the peak is the highest that fits (bisection, Algorithm 2)
    need = transition_distance(50.0, vp * 1.001, AM, JM) + transition_distance(
        vp * 1.001, 20.0, AM, JM
    )
    assert need > 40.0


def _ruckig_duration(d: float, v1: float, v2: float, vmax: float) -> float:
    ruckig = pytest.importorskip("ruckig")
    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [v1]
    inp.current_acceleration = [0.0]
    inp.target_position = [d]
    inp.target_velocity = [v2]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [vmax]
    inp.max_acceleration = [AM]
    inp.max_jerk = [JM]
    otg = ruckig.Ruckig(1)
    traj = ruckig.Trajectory(1)
    res = otg.calculate(inp, traj)
    assert res in (ruckig.Result.Working, ruckig.Result.Finished), res
    return float(traj.duration)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(d=st.floats(0.5, 400.0), vmax=st.floats(20.0, 600.0))
def test_rest_to_rest_duration_matches_ruckig(d: float, vmax: float) -> None:
    vp = float(reachable_peak(0.0, 0.0, d, vmax, AM, JM))
    ours = bell_duration(0.0, 0.0, vp, d, AM, JM)
    theirs = _ruckig_duration(d, 0.0, 0.0, vmax)
    assert ours == pytest.approx(theirs, rel=1e-6, abs=1e-9), (d, vmax, ours, theirs)


@settings(derandomize=True, max_examples=80, deadline=None)
@given(
    v1=st.floats(0.0, 400.0),
    v2=st.floats(0.0, 400.0),
    extra=st.floats(0.0, 300.0),
    vtop=st.floats(0.0, 300.0),
)
def test_velocity_to_velocity_duration_matches_ruckig(
    v1: float, v2: float, extra: float, vtop: float
) -> None:
    vmax = max(v1, v2) + vtop + 1.0
    d = float(transition_distance(v1, v2, AM, JM)) + extra + 1e-3
    vp = float(reachable_peak(v1, v2, d, vmax, AM, JM))
    ours = bell_duration(v1, v2, vp, d, AM, JM)
    theirs = _ruckig_duration(d, v1, v2, vmax)
    assert ours == pytest.approx(theirs, rel=1e-5, abs=1e-7), (v1, v2, d, vmax, ours, theirs)


def test_vectorized_bell_durations_match_the_pieces() -> None:
    from cnc_emu.planning.scurve import bell_durations

    rng = np.random.default_rng(5)
    v1, v2 = rng.uniform(0, 300, 50), rng.uniform(0, 300, 50)
    d = transition_distance(v1, v2, AM, JM) + rng.uniform(0.01, 100, 50)
    vp = reachable_peak(v1, v2, d, np.maximum(v1, v2) + 200.0, AM, JM)
    closed = bell_durations(v1, v2, vp, d, AM, JM)
    pieces = [bell_duration(v1[i], v2[i], vp[i], d[i], AM, JM) for i in range(50)]
    assert np.allclose(closed, pieces, rtol=1e-12, atol=1e-12)
