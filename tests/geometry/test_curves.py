"""Curves against independent oracles: de Boor written here, dense sampling, closed forms."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cnc_emu.errors import GeometryError
from cnc_emu.geometry import Arc, Line, Nurbs


def de_boor_nurbs(u: float, p: int, knots, pts, w) -> np.ndarray:
    """Textbook de Boor on homogeneous points (independent of scipy)."""
    knots = np.asarray(knots, float)
    hom = np.hstack(
        [np.asarray(pts, float) * np.asarray(w, float)[:, None], np.asarray(w)[:, None]]
    )
    n = len(pts) - 1
    if u >= knots[n + 1]:
        k = n
    else:
        k = int(np.searchsorted(knots, u, side="right") - 1)
    d = [hom[j + k - p].copy() for j in range(p + 1)]
    for r in range(1, p + 1):
        for j in range(p, r - 1, -1):
            den = knots[j + 1 + k - r] - knots[j + k - p]
            alpha = 0.0 if den == 0 else (u - knots[j + k - p]) / den
            d[j] = (1.0 - alpha) * d[j - 1] + alpha * d[j]
    return d[p][:3] / d[p][3]


@st.composite
def nurbs_data(draw):
    p = draw(st.integers(1, 5))
    n = draw(st.integers(p + 1, p + 8))
    rnd = np.random.default_rng(draw(st.integers(0, 2**31)))
    pts = rnd.uniform(-50, 50, size=(n, 3))
    w = rnd.uniform(0.3, 3.0, size=n)
    inner = np.sort(rnd.uniform(0, 1, size=n - p - 1))
    knots = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)]) * 7.0 - 2.0
    return p, knots, pts, w


@settings(max_examples=40, derandomize=True, deadline=None)
@given(nurbs_data())
def test_nurbs_matches_de_boor_and_finite_differences(data):
    p, knots, pts, w = data
    c = Nurbs(p, knots, pts, w)
    kn = (knots - knots[0]) / (knots[-1] - knots[0])
    us = np.linspace(0, 1, 23)
    got = c(us)
    want = np.array([de_boor_nurbs(u, p, kn, pts, w) for u in us])
    np.testing.assert_allclose(got, want, atol=1e-9, err_msg=f"p={p} knots={knots.tolist()}")
    # derivatives against central differences of the independent evaluator, away from knots
    h = 1e-6
    for u in np.linspace(0.03, 0.97, 9):
        if np.min(np.abs(kn - u)) < 1e-3:
            continue
        d1 = c.derivatives([u], 1)[1][0]
        fd = (de_boor_nurbs(u + h, p, kn, pts, w) - de_boor_nurbs(u - h, p, kn, pts, w)) / (2 * h)
        np.testing.assert_allclose(d1, fd, rtol=1e-4, atol=1e-4 * (1 + np.abs(fd).max()))


def test_nurbs_higher_derivatives_by_differences():
    c = Nurbs(
        4,
        [0, 0, 0, 0, 0, 0.4, 1, 1, 1, 1, 1],
        [[0, 0, 0], [1, 3, 1], [4, 2, -1], [6, -1, 2], [8, 0, 0], [9, 2, 1]],
        [1, 0.7, 1.5, 1.0, 2.0, 1.0],
    )
    h = 1e-4
    for u in (0.1, 0.3, 0.55, 0.8):
        d = c.derivatives([u - h, u, u + h], 3)
        np.testing.assert_allclose(d[2][1], (d[1][2] - d[1][0]) / (2 * h), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(d[3][1], (d[2][2] - d[2][0]) / (2 * h), rtol=1e-5, atol=1e-5)


@settings(max_examples=25, derandomize=True, deadline=None)
@given(nurbs_data())
def test_arc_length_against_dense_sampling(data):
    p, knots, pts, w = data
    c = Nurbs(p, knots, pts, w)
    u = np.union1d(np.linspace(0, 1, 400001), c.knots)  # knots too: corners of degree 1
    chord = np.sum(np.linalg.norm(np.diff(c(u), axis=0), axis=1))
    assert c.length == pytest.approx(chord, rel=2e-6)
    assert c.length >= chord * (1 - 1e-12)  # a chord sum never exceeds the arc length


def test_arc_length_inverse_is_exact():
    c = Nurbs(
        3,
        [0, 0, 0, 0, 0.3, 0.6, 1, 1, 1, 1],
        [[0, 0, 0], [10, 40, 0], [30, -20, 5], [50, 30, 0], [70, 0, 0], [90, 10, 0]],
        [1, 2, 0.5, 1, 3, 1],
    )
    s = np.linspace(0, c.length, 101)
    u = c.u_at_length(s)
    back = c.arc_length_between(np.zeros_like(u), u)
    np.testing.assert_allclose(back, s, atol=1e-9 * c.length)


def test_arc_closed_forms():
    a = Arc((10, 0, 0), (0, 10, 0), (0, 0, 0), (0, 0, 1), 1)
    assert a.length == pytest.approx(10 * math.pi / 2)
    np.testing.assert_allclose(a.curvature([0.0, 5.0]), 0.1)
    np.testing.assert_allclose(a.end, [0, 10, 0], atol=1e-12)
    cw = Arc((10, 0, 0), (0, 10, 0), (0, 0, 0), (0, 0, 1), -1)
    assert cw.length == pytest.approx(10 * 3 * math.pi / 2)
    full = Arc((10, 0, 0), (10, 0, 0), (0, 0, 0), (0, 0, 1), 2)
    assert full.length == pytest.approx(2 * 2 * math.pi * 10)
    helix = Arc((5, 0, 0), (5, 0, 3), (0, 0, 0), (0, 0, 1), 1)
    assert helix.length == pytest.approx(math.hypot(2 * math.pi * 5, 3))
    u = np.linspace(0, helix.length, 200001)
    chord = np.sum(np.linalg.norm(np.diff(helix(u), axis=0), axis=1))
    assert helix.length == pytest.approx(chord, rel=1e-8)
    # derivatives are consistent
    h = 1e-5
    d = helix.derivatives([1 - h, 1, 1 + h], 3)
    np.testing.assert_allclose(d[1][1], (d[0][2] - d[0][0]) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(d[3][1], (d[2][2] - d[2][0]) / (2 * h), atol=1e-6)
    assert np.linalg.norm(d[1][1]) == pytest.approx(1.0)


def test_arc_in_other_planes():
    # G18 (XZ plane, normal -Y as LinuxCNC uses for G18 CCW) and G19
    a = Arc((10, 0, 0), (0, 0, 10), (0, 0, 0), (0, -1, 0), 1)
    assert a.length == pytest.approx(5 * math.pi)
    mid = a(a.length / 2)[0]
    np.testing.assert_allclose(np.linalg.norm(mid), 10)


def test_line():
    ln = Line((0, 0, 0), (3, 4, 0))
    assert ln.length == 5
    np.testing.assert_allclose(ln(2.5), [[1.5, 2, 0]])
    assert ln.curvature([1.0])[0] == 0


@pytest.mark.parametrize(
    "args, msg",
    [
        ((3, [0, 0, 0, 1, 1, 1, 1], [[0, 0, 0]] * 4, None), "knots"),
        ((3, [0, 0, 0, 0, 1, 1, 1, 1], [[0, 0, 0]] * 4, [1, 1, 0, 1]), "weights"),
        ((2, [0, 0, 0, 0.5, 0.4, 1, 1, 1], [[0, 0, 0]] * 5, None), "non-decreasing"),
        ((2, [0, 0, 0.1, 0.5, 0.6, 1, 1, 1], [[0, 0, 0]] * 5, None), "clamped"),
        ((2, [0, 0, 0, 0.5, 0.5, 0.5, 1, 1, 1], [[0, 0, 0]] * 6, None), "multiplicity"),
    ],
)
def test_nurbs_rejects_degenerate(args, msg):
    with pytest.raises(GeometryError, match=msg):
        Nurbs(*args)


def test_degenerate_line_and_arc():
    with pytest.raises(GeometryError):
        Line((1, 1, 1), (1, 1, 1))
    with pytest.raises(GeometryError):
        Arc((0, 0, 0), (1, 0, 0), (0, 0, 0))


@settings(max_examples=15, derandomize=True, deadline=None)
@given(st.integers(0, 2**31))
def test_arc_length_inverse_on_heavily_weighted_nurbs(seed):
    """Weights up to 100 make the speed vary sharply inside a table interval."""
    rnd = np.random.default_rng(seed)
    n, p = 8, 3
    pts = rnd.uniform(-30, 30, size=(n, 3))
    w = np.exp(rnd.uniform(np.log(0.05), np.log(100.0), size=n))
    knots = np.concatenate([np.zeros(p + 1), np.sort(rnd.uniform(0, 1, n - p - 1)), np.ones(p + 1)])
    c = Nurbs(p, knots, pts, w)
    s = np.linspace(0, c.length, 997)
    u = c.u_at_length(s)
    assert np.all(np.diff(u) >= 0)
    back = c.arc_length_between(np.zeros_like(u), u)
    err = np.max(np.abs(back - s))
    assert err <= 1e-9 * max(1.0, c.length), f"seed={seed} err={err} w={w.tolist()}"


def test_arc_with_radius_mismatch_ends_exactly_at_the_end_point():
    """A small start/end radius mismatch becomes a spiral that reaches the programmed end."""
    end = (0.0, 10.0004, 0.5)
    a = Arc((10, 0, 0), end, (0, 0, 0), (0, 0, 1), 1)
    assert a.spiral
    np.testing.assert_allclose(a.end, end, atol=1e-12)
    u = np.linspace(*a.interval, 200001)
    chord = np.sum(np.linalg.norm(np.diff(a(u), axis=0), axis=1))
    assert a.length == pytest.approx(chord, rel=1e-8)
    s = np.linspace(0, a.length, 51)
    np.testing.assert_allclose(a.arc_length_between(np.zeros(51), a.u_at_length(s)), s, atol=1e-9)
    h = 1e-5
    for uc in (0.5, 7.0, 15.0):
        d = a.derivatives([uc - h, uc, uc + h], 3)
        np.testing.assert_allclose(d[1][1], (d[0][2] - d[0][0]) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(d[2][1], (d[1][2] - d[1][0]) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(d[3][1], (d[2][2] - d[2][0]) / (2 * h), atol=1e-5)
    assert a.curvature([7.0])[0] == pytest.approx(
        10.0002 / (10.0002**2 + (0.5 / (np.pi / 2)) ** 2), rel=1e-4
    )


def test_arc_length_between_splits_at_every_inner_breakpoint():
    """Intervals spanning many degree-1 knots (corners of the speed) integrate each span alone:
    against the exact polyline lengths, in any order of the intervals and across none, one and
    many breakpoints."""
    rnd = np.random.default_rng(11)
    pts = rnd.uniform(-20, 20, size=(40, 3))
    knots = np.concatenate(([0.0], np.sort(rnd.uniform(0, 1, 38)), [1.0]))
    c = Nurbs(1, np.concatenate(([0.0], knots, [1.0])), pts)
    kn = c.knots[1:-1]  # the polyline's vertices are at these parameters
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate(([0.0], np.cumsum(seg)))

    def exact(u: np.ndarray) -> np.ndarray:  # arc length from 0 to u along the polyline
        k = np.clip(np.searchsorted(kn, u, side="right") - 1, 0, len(seg) - 1)
        return cum[k] + seg[k] * (u - kn[k]) / (kn[k + 1] - kn[k])

    a = rnd.uniform(0, 1, 300)
    b = rnd.uniform(0, 1, 300)
    b[:20] = a[:20]  # empty intervals
    b[20:40] = np.minimum(a[20:40] + 1e-6, 1.0)  # inside one span mostly
    got = c.arc_length_between(a, b)
    np.testing.assert_allclose(got, exact(b) - exact(a), rtol=1e-10, atol=1e-10)


@pytest.mark.timeout(120)
def test_the_arc_length_of_a_tiny_blend_far_from_the_origin_converges() -> None:
    """A 5e-5 mm quintic corner blend 17 mm from the origin (the blend between two 1e-4 mm
    moves): its speed carries rounding noise of about 1e-10 of itself, so the two Gauss rules
    never agreed to 1e-11 and every interval was halved again until memory ran out."""
    from cnc_emu.geometry.blend import BezierCurve

    pts = np.array(
        [
            [3.4630635, -17.0942755, -5.861146],
            [3.4630684100382827, -17.094281864864442, -5.861140908108447],
            [3.4630733200765653, -17.094288229728882, -5.861135816216894],
            [3.463072638467946, -17.094298642505876, -5.861132],
            [3.4630668188802005, -17.094306171100257, -5.861132],
            [3.463060999236845, -17.09431369965165, -5.861132],
        ]
    )
    c = BezierCurve(pts)
    length = c.length
    x = c(np.linspace(0.0, 1.0, 200001))
    poly = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))
    assert length == pytest.approx(poly, rel=1e-6)
