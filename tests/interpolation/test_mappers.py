"""Mappers against the exact arc length (adaptive quadrature) and against scipy's integrator."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from interp_curves import star_nurbs
from scipy.integrate import quad

from cnc_emu.errors import PluginError
from cnc_emu.geometry import Arc, Line, Nurbs
from cnc_emu.interpolation.mappers import (
    ExactMapper,
    FcpMapper,
    PrevTick,
    Taylor1Mapper,
    Taylor2Mapper,
    fit_fcp,
    get_mapper,
    poly_eval,
)


def true_length(curve, u: float) -> float:
    """Arc length from 0 to u by scipy.integrate.quad (split at the knots)."""
    pts = [b for b in curve.breakpoints() if b < u]
    total, lo = 0.0, 0.0
    for b in [*pts, u]:
        val, _ = quad(
            lambda x: float(curve.speed(np.array([x]))[0]),
            lo,
            b,
            epsabs=1e-13,
            epsrel=1e-13,
            limit=200,
        )
        total += val
        lo = b
    return total


@pytest.fixture
def star():
    return star_nurbs()


def test_registered_names():
    for name, cls in [
        ("exact", ExactMapper),
        ("fcp", FcpMapper),
        ("taylor1", Taylor1Mapper),
        ("taylor2", Taylor2Mapper),
    ]:
        assert isinstance(get_mapper(name), cls)
    with pytest.raises(PluginError, match="known"):
        get_mapper("nope")


def test_exact_meets_arc_length_to_round_off(star):
    m = ExactMapper()
    s = np.linspace(0, star.length, 5001)
    u = m.map(star, s, s * 0, s * 0, 1e-3)
    assert np.all(np.diff(u) > 0)
    got = star.arc_length_table(u)
    assert np.max(np.abs(got - s)) < 1e-10 * star.length
    # a few points against scipy's quad (independent integrator)
    for k in (137, 2500, 4999):
        assert abs(true_length(star, float(u[k])) - s[k]) < 1e-9


def test_exact_relative_displacement_per_period(star):
    s = np.linspace(0, star.length, 20001)
    u = ExactMapper().map(star, s, s * 0, s * 0, 1e-3)
    ds = star.arc_length_between(u[:-1], u[1:])
    assert np.max(np.abs(ds - np.diff(s)) / np.diff(s)) < 1e-8


def test_lines_and_arcs_are_identity():
    ln = Line([0, 0, 0], [3, 4, 0])
    arc = Arc([1, 0, 0], [0, 1, 0], [0, 0, 0])
    s = np.array([0.0, 1.0, 2.5, 5.0, 7.0])
    for name in ("exact", "fcp", "taylor1", "taylor2"):
        m = get_mapper(name)
        np.testing.assert_array_equal(m.map(ln, s, s, s, 1e-3), np.clip(s, 0, 5))
        ss = np.linspace(0, arc.length, 7)
        np.testing.assert_array_equal(m.map(arc, ss, ss, ss, 1e-3), ss)


def test_fcp_kkt_meets_boundary_conditions():
    lam = np.linspace(0, 1, 30)
    m = np.sin(lam) + 0.1 * lam**3
    bc = np.array([0.0, 1.0, 0.0, np.sin(1) + 0.1, np.cos(1) + 0.3, -np.sin(1) + 0.6])
    tau = fit_fcp(m, lam, bc)
    d1 = np.polyder(tau)
    d2 = np.polyder(d1)
    np.testing.assert_allclose(
        [
            np.polyval(tau, 0),
            np.polyval(d1, 0),
            np.polyval(d2, 0),
            np.polyval(tau, 1),
            np.polyval(d1, 1),
            np.polyval(d2, 1),
        ],
        bc,
        atol=1e-10,
    )
    np.testing.assert_allclose(poly_eval(tau, lam), np.polyval(tau, lam), atol=1e-14)
    assert np.max(np.abs(poly_eval(tau, lam) - m)) < 1e-6


def test_fcp_eq39_and_fluctuation(star):
    m = FcpMapper()
    tab = m.prepared(star)
    assert len(tab.pieces) > 1  # the star needs several polynomials
    assert abs(tab.pieces[0].S0) < 1e-12 and abs(tab.pieces[-1].S1 - star.length) < 1e-9
    # contiguous pieces
    for a, b in zip(tab.pieces[:-1], tab.pieces[1:]):
        assert a.S1 == b.S0
    s = np.linspace(0, star.length, 40001)
    u = m.map(star, s, s * 0, s * 0, 1e-3)
    ds = star.arc_length_between(u[:-1], u[1:])
    fl = np.abs(ds - np.diff(s)) / np.diff(s)
    assert fl.max() < 1e-3
    assert fl.max() > 1e-12  # it is an approximation, not the exact inverse


def test_fcp_is_continuous_across_pieces(star):
    m = FcpMapper()
    tab = m.prepared(star)
    b = np.array([p.S1 for p in tab.pieces[:-1]])
    eps = 1e-7
    left = m.map(star, b - eps, b * 0, b * 0, 1e-3)
    right = m.map(star, b + eps, b * 0, b * 0, 1e-3)
    assert np.max(np.abs(right - left)) < 1e-7


def test_taylor_second_order_beats_first(star):
    # constant feed: s = v t
    T, v = 1e-3, 200.0
    n = int(star.length / (v * T)) - 2
    s = v * T * np.arange(n)
    vv = np.full(n, v)
    aa = np.zeros(n)
    exact = ExactMapper().map(star, s, vv, aa, T)
    errs = []
    for cls in (Taylor1Mapper, Taylor2Mapper):
        u = cls().map(star, s, vv, aa, T)
        errs.append(np.max(np.abs(star.arc_length_table(u) - star.arc_length_table(exact))))
    assert errs[1] < errs[0]
    assert errs[0] > 1e-4  # first order drifts visibly over the star


def test_taylor_continues_from_previous_tick(star):
    T = 1e-3
    s = np.linspace(0, 10, 11)
    v = np.full(11, 10.0 / T / 10)
    m = Taylor2Mapper()
    whole = m.map(star, s, v, v * 0, T)
    first = m.map(star, s[:5], v[:5], v[:5] * 0, T)
    rest = m.map(star, s[5:], v[5:], v[5:] * 0, T, PrevTick(float(first[-1]), float(v[4]), 0.0))
    np.testing.assert_allclose(np.concatenate([first, rest]), whole, rtol=0, atol=1e-15)


@settings(derandomize=True, max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 5))
def test_exact_on_random_nurbs(seed, p):
    rnd = np.random.default_rng(seed)
    n = p + 1 + int(rnd.integers(0, 6))
    pts = rnd.uniform(-30, 30, size=(n, 3))
    w = rnd.uniform(0.3, 3.0, size=n)
    inner = np.sort(rnd.uniform(0.05, 0.95, n - p - 1))
    kv = np.concatenate([[0] * (p + 1), inner, [1] * (p + 1)])
    c = Nurbs(p, kv, pts, w)
    s = np.sort(rnd.uniform(0, c.length, 300))
    u = ExactMapper().map(c, s, s * 0, s * 0, 1e-3)
    err = np.abs(c.arc_length_table(u) - s)
    assert err.max() < 1e-9 * max(1.0, c.length), (seed, p, err.max())


def test_fcp_pieces_meet_eq39_or_are_minimal(star):
    m = FcpMapper(tolerance=1e-9)
    tab = m.prepared(star)
    assert tab.nodes >= 32 * (len(star.breakpoints()) + 1)
    for p in tab.pieces:
        assert p.test_error <= 1e-9 or p.S1 - p.S0 < star.length / 8
    # a looser tolerance needs fewer polynomials
    assert len(FcpMapper(tolerance=1e-6).prepared(star).pieces) < len(tab.pieces)


def test_exact_through_a_cusp():
    # a triple control point: C'(1/3) = 0, u(S) has an infinite slope there
    pts = [[0, 0, 0], [10, 0, 0], [10, 0, 0], [10, 0, 0], [10, 10, 0], [20, 10, 0]]
    c = Nurbs(3, [0, 0, 0, 0, 1 / 3, 2 / 3, 1, 1, 1, 1], pts)
    s = np.linspace(0, c.length, 2001)
    for name in ("exact", "fcp", "taylor1", "taylor2"):
        u = get_mapper(name).map(c, s, s * 0 + 100, s * 0, 1e-3)
        assert np.all(np.isfinite(u)) and np.all(np.diff(u) >= 0), name
    u = ExactMapper().map(c, s, s * 0, s * 0, 1e-3)
    assert np.max(np.abs(c.arc_length_table(u) - s)) < 1e-9


@pytest.mark.parametrize("weight", [1.0, 3.0])
def test_exact_mapper_compiled_newton_matches_the_array_version(weight, monkeypatch):
    """The compiled map of the exact mapper on a NURBS (deboor.nurbs_arc_map_batch: tick by
    tick, no table) gives the array version's (table + Newton) positions to 1e-11 mm over the
    whole 250 mm star (measured: 3.3e-12 mm), at round-off in arc length."""
    from cnc_emu.geometry import deboor

    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    curve = star_nurbs(weight)
    rng = np.random.default_rng(11)
    s = np.sort(rng.uniform(0.0, curve.length, 3000))
    v, a = np.zeros_like(s), np.zeros_like(s)
    compiled = ExactMapper().map(curve, s, v, a, 1e-3)
    monkeypatch.setattr(deboor, "HAVE_NUMBA", False)
    plain = ExactMapper().map(curve, s, v, a, 1e-3)
    assert np.max(np.abs(curve(compiled) - curve(plain))) <= 1e-11
    for k in rng.choice(len(s), 5, replace=False):
        assert abs(true_length(curve, float(compiled[k])) - s[k]) < 1e-9
    err = curve.arc_length_between(np.zeros_like(compiled), compiled) - s
    assert np.max(np.abs(err)) < 1e-12 * max(1.0, curve.length)


def _window_of_curves() -> list:
    """Consecutive curves of several kinds: Bézier blends of degree 2–5, a rational NURBS of
    several spans, a clamped cubic with a double knot."""
    from cnc_emu.geometry.blend import BezierCurve

    rnd = np.random.default_rng(5)
    curves = []
    for deg in (2, 3, 4, 5, 3):
        curves.append(BezierCurve(rnd.uniform(-2, 2, size=(deg + 1, 3))))
    pts = rnd.uniform(-20, 20, size=(7, 3))
    curves.append(Nurbs(3, [0, 0, 0, 0, 0.2, 0.5, 0.7, 1, 1, 1, 1], pts, rnd.uniform(0.5, 2, 7)))
    curves.append(Nurbs(3, [0, 0, 0, 0, 0.4, 0.4, 1, 1, 1, 1], pts[:6]))
    from cnc_emu.geometry.smoothing import SubCurve

    curves.append(SubCurve(curves[5], 0.3, 0.65))  # a trimmed piece, ending inside a span
    return curves


def test_exact_batch_over_many_curves_is_exact_and_as_one_by_one():
    from scipy.interpolate import BSpline

    from cnc_emu.geometry import deboor

    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    curves = _window_of_curves()
    rnd = np.random.default_rng(9)
    runs = [np.sort(rnd.uniform(0, c.length, 40 + 30 * k)) for k, c in enumerate(curves)]
    runs[0][-1] = curves[0].length  # the curve's end
    u_all, xyz_all, _ = ExactMapper().map_nurbs(curves, runs, [None] * len(curves))
    for c, s, u, xyz in zip(curves, runs, u_all, xyz_all, strict=True):
        one_u, one_xyz, _ = ExactMapper().map_nurbs([c], [s], [None])
        assert np.array_equal(u, one_u[0]) and np.array_equal(xyz, one_xyz[0])
        err = c.arc_length_between(np.full_like(u, c.interval[0]), u) - s
        assert np.max(np.abs(err)) < 1e-9 * max(1.0, c.length)
        # the points against scipy's BSpline of the homogeneous curve at the same u
        base = getattr(c, "base", c)
        assert c.interval[0] <= u[0] and u[-1] <= c.interval[1]
        h = BSpline(base.knots, base._hom, base.degree)(u)
        assert np.max(np.abs(xyz - h[:, :3] / h[:, 3:])) < 1e-9
        assert np.all(np.diff(u) >= 0)


def test_exact_batch_continues_from_the_previous_tick():
    from cnc_emu.geometry import deboor

    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    c = _window_of_curves()[5]
    s = np.linspace(0, c.length, 500)
    whole = ExactMapper().map(c, s, s * 0, s * 0, 1e-3)
    m = ExactMapper()
    (first,), _, (res,) = m.map_nurbs([c], [s[:200]], [None])
    # the tick before: its u, its s and the residual S(u) − s the map left there
    prev = PrevTick(float(first[-1]), 0.0, 0.0, float(s[199]), float(res[-1]))
    rest = m.map(c, s[200:], s[200:] * 0, s[200:] * 0, 1e-3, prev)
    assert np.array_equal(np.concatenate([first, rest]), whole)  # the same tick chain
    assert np.max(np.abs(res)) <= 4 * np.finfo(float).eps * max(1.0, c.length)
    # without the residual the chain differs at round-off only
    rest0 = m.map(c, s[200:], s[200:] * 0, s[200:] * 0, 1e-3, PrevTick(prev.u, 0, 0, prev.s))
    assert np.max(np.abs(c(rest0) - c(rest))) < 1e-12


def test_exact_batch_does_not_drift_into_the_curve_end():
    """Ticks all along the 250 mm star (steps of 137 µm down to 10 µm), then ticks of 1 µm into
    its end: each tick's own arc length (the curve's quadrature between consecutive u) is its
    commanded Δs to 3e-7 relative (measured 7.7e-8). The map carries the residual Newton leaves
    under its tolerance into the next tick, apart from s: left out, or added to s, the residuals
    or the roundings of s add up along the curve (up to 9e-7 here, 1.2e-5 on the fan's end)."""
    from cnc_emu.geometry import deboor

    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    curve = star_nurbs(3.0)
    L = curve.length
    end = L - np.array([4e-6, 3e-6, 2e-6, 1e-6, 0.0])
    for step in (0.137, 0.05, 0.02, 0.01):
        s = np.concatenate([np.arange(0.0, L - 0.01, step), end])
        u = ExactMapper().map(curve, s, s * 0, s * 0, 1e-3)
        arc = curve.arc_length_between(u[-5:-1], u[-4:])
        rel = np.abs(arc - np.diff(end)) / np.diff(end)
        assert np.max(rel) < 3e-7, (step, rel)
