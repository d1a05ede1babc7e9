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
