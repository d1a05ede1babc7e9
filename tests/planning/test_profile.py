"""The constant-jerk piece cubic (`constant_jerk_state`) against numerical integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cnc_emu.planning.profile import FeedProfile, constant_jerk_state


@pytest.mark.parametrize("seed", range(20))
def test_cubic_matches_integration_of_constant_jerk(seed):
    rng = np.random.default_rng(seed)
    s0, v0, a0 = rng.uniform(-50, 50), rng.uniform(0, 300), rng.uniform(-3000, 3000)
    j, tau = rng.uniform(-5e4, 5e4), rng.uniform(0, 0.05)
    sol = solve_ivp(lambda _t, y: [y[1], y[2], j], (0.0, tau), [s0, v0, a0], rtol=1e-12, atol=1e-12)
    got = constant_jerk_state(s0, v0, a0, j, tau)
    np.testing.assert_allclose(got, sol.y[:, -1], rtol=1e-9, atol=1e-9, err_msg=f"seed {seed}")


def test_cubic_broadcasts_and_matches_scalar_calls():
    rng = np.random.default_rng(7)
    s0, v0, a0, j = (rng.uniform(-1, 1, 5) * k for k in (10, 100, 1e3, 1e4))
    tau = rng.uniform(0, 0.01, (3, 5))
    s, v, a = constant_jerk_state(s0, v0, a0, j, tau)
    assert s.shape == v.shape == a.shape == (3, 5)
    for r in range(3):
        for c in range(5):
            assert (s[r, c], v[r, c], a[r, c]) == constant_jerk_state(
                s0[c], v0[c], a0[c], j[c], tau[r, c]
            )


def test_profile_sample_and_piece_ends_use_the_same_cubic():
    # two pieces: jerk up from rest, then constant acceleration
    t = np.array([0.0, 0.01, 0.03])
    v1 = 0.5 * 1e4 * 0.01**2
    s1 = 1e4 * 0.01**3 / 6
    a1 = 1e4 * 0.01
    s2, v2, _ = constant_jerk_state(s1, v1, a1, 0.0, 0.02)
    prof = FeedProfile(
        t=t,
        s=np.array([0.0, s1, s2]),
        v=np.array([0.0, v1, v2]),
        a=np.array([0.0, a1]),
        j=np.array([1e4, 0.0]),
    )
    prof.validate()
    s, v, a, _ = prof.sample(np.array([0.005, 0.02]))
    np.testing.assert_allclose(s, [1e4 * 0.005**3 / 6, s1 + v1 * 0.01 + a1 * 0.01**2 / 2])
    np.testing.assert_allclose(v, [0.5 * 1e4 * 0.005**2, v1 + a1 * 0.01])
    np.testing.assert_allclose(a, [1e4 * 0.005, a1])
