"""The batched de Boor evaluation against scipy's BSpline (seeded random splines)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BSpline

from cnc_emu.geometry import deboor
from cnc_emu.geometry.deboor import bspline_derivatives, nurbs_derivatives


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("compiled", [True, False])
def test_value_and_derivatives_match_scipy(seed, compiled, monkeypatch):
    if compiled and not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    monkeypatch.setattr(deboor, "HAVE_NUMBA", compiled)
    rng = np.random.default_rng(seed)
    for trial in range(60):
        p = int(rng.integers(1, 6))
        n_ctrl = int(rng.integers(p + 1, p + 12))
        inner = np.sort(rng.uniform(0, 1, n_ctrl - p - 1))
        if p == 5 and len(inner) > 1:
            inner[1] = inner[0]  # a double knot
        t = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])
        c = rng.uniform(-5, 5, (n_ctrl, 4))
        u = np.concatenate([rng.uniform(0, 1, 100), [0.0, 1.0], inner])
        ours = bspline_derivatives(t, c, p, u, 3)
        spl = BSpline(t, c, p, extrapolate=False)
        for k in range(4):
            ref = (spl if k == 0 else spl.derivative(k))(u) if k <= p else np.zeros((len(u), 4))
            scale = max(1.0, float(np.max(np.abs(ref))))
            err = float(np.max(np.abs(ours[k] - ref))) / scale
            assert err < 1e-11, f"seed {seed} trial {trial}: degree {p}, order {k}, knots {t}"


def test_nurbs_quotient_rule_matches_the_homogeneous_form():
    rng = np.random.default_rng(7)
    p, n_ctrl = 3, 9
    t = np.concatenate([np.zeros(4), np.sort(rng.uniform(0, 1, n_ctrl - 4)), np.ones(4)])
    pts = rng.uniform(-50, 50, (n_ctrl, 3))
    w = rng.uniform(0.5, 3.0, n_ctrl)
    hom = np.hstack([pts * w[:, None], w[:, None]])
    u = rng.uniform(0, 1, 500)
    d = nurbs_derivatives(t, hom, p, u, 3)
    # numerical differentiation of the rational curve itself
    spl = BSpline(t, hom, p)

    def c(x):
        h = spl(x)
        return h[:, :3] / h[:, 3:4]

    e = 1e-5
    np.testing.assert_allclose(d[0], c(u), rtol=1e-12, atol=1e-10)
    inside = (u > 2 * e) & (u < 1 - 2 * e)
    fd1 = (c(u + e) - c(u - e)) / (2 * e)
    fd2 = (c(u + e) - 2 * c(u) + c(u - e)) / e**2
    knots_near = np.min(np.abs(u[:, None] - t[None, 4:-4]), axis=1) > 3 * e
    sel = inside & knots_near
    np.testing.assert_allclose(d[1][sel], fd1[sel], rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(d[2][sel], fd2[sel], rtol=1e-3, atol=1e-1)


@pytest.mark.parametrize("seed", range(3))
def test_fused_speed_is_the_norm_of_the_first_derivative(seed):
    """nurbs_speed: bit-identical to ‖nurbs_derivatives(…, 1)[1]‖ (compiled), and against
    scipy's BSpline (the quotient rule on its homogeneous value and first derivative)."""
    rng = np.random.default_rng(100 + seed)
    for trial in range(40):
        p = int(rng.integers(1, 6))
        n_ctrl = int(rng.integers(p + 1, p + 12))
        inner = np.sort(rng.uniform(0, 1, n_ctrl - p - 1))
        if p >= 3 and len(inner) > 1:
            inner[1] = inner[0]  # a double knot
        t = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])
        pts = rng.uniform(-50, 50, (n_ctrl, 3))
        w = rng.uniform(0.3, 3.0, n_ctrl) if trial % 2 else np.ones(n_ctrl)
        hom = np.hstack([pts * w[:, None], w[:, None]])
        u = np.concatenate([rng.uniform(0, 1, 200), [0.0, 1.0, -0.5, 1.5], inner])
        ours = deboor.nurbs_speed(t, hom, p, u)
        chain = np.linalg.norm(nurbs_derivatives(t, hom, p, u, 1)[1], axis=1)
        if deboor.HAVE_NUMBA:
            assert np.array_equal(ours, chain), f"trial {trial}: degree {p}"
        spl = BSpline(t, hom, p, extrapolate=False)
        uc = np.clip(u, 0.0, 1.0)
        h0, h1 = spl(uc), spl.derivative(1)(uc)
        ref = np.linalg.norm((h1[:, :3] - h1[:, 3:4] * h0[:, :3] / h0[:, 3:4]) / h0[:, 3:4], axis=1)
        np.testing.assert_allclose(ours, ref, rtol=1e-10, atol=1e-9 * float(np.max(ref)))


def test_fused_speed_without_numba_matches(monkeypatch):
    rng = np.random.default_rng(5)
    t = np.concatenate([np.zeros(4), np.sort(rng.uniform(0, 1, 5)), np.ones(4)])
    hom = np.hstack([rng.uniform(-5, 5, (9, 3)), rng.uniform(0.5, 2.0, (9, 1))])
    u = rng.uniform(0, 1, 300)
    compiled = deboor.nurbs_speed(t, hom, 3, u)
    monkeypatch.setattr(deboor, "HAVE_NUMBA", False)
    np.testing.assert_allclose(deboor.nurbs_speed(t, hom, 3, u), compiled, rtol=1e-13)


@pytest.mark.parametrize("seed", range(3))
def test_power_spans_are_the_spline_per_span(seed):
    """power_spans: per-span Taylor polynomials equal to scipy's BSpline (value and first
    derivative) inside every span, double knots included."""
    rng = np.random.default_rng(200 + seed)
    for _trial in range(30):
        p = int(rng.integers(1, 6))
        n_ctrl = int(rng.integers(p + 1, p + 12))
        inner = np.sort(rng.uniform(0, 1, n_ctrl - p - 1))
        if p >= 2 and len(inner) > 2:
            inner[2] = inner[1]
        t = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])
        hom = np.hstack([rng.uniform(-50, 50, (n_ctrl, 3)), rng.uniform(0.3, 3.0, (n_ctrl, 1))])
        starts, coef = deboor.power_spans(t, hom, p)
        assert coef.shape == (len(starts), p + 1, 4)
        u = np.concatenate([rng.uniform(0, 1, 300), [0.0, 1.0]])
        k = np.clip(np.searchsorted(starts, u, side="right") - 1, 0, len(starts) - 1)
        tau = u - starts[k]
        val = sum(coef[k, j] * tau[:, None] ** j for j in range(p + 1))
        der = sum(j * coef[k, j] * tau[:, None] ** (j - 1) for j in range(1, p + 1))
        spl = BSpline(t, hom, p)
        scale = float(np.max(np.abs(hom)))
        np.testing.assert_allclose(val, spl(u), rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(der, spl.derivative(1)(u), rtol=1e-9, atol=1e-9 * scale)


def test_compiled_arc_lengths_match_the_curve_quadrature():
    """nurbs_arc_lengths (power-span speed, compiled) against Nurbs.arc_length_between."""
    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    from cnc_emu.geometry import curves
    from cnc_emu.geometry.curves import Nurbs

    rng = np.random.default_rng(9)
    t = np.concatenate([np.zeros(4), np.sort(rng.uniform(0, 1, 8)), np.ones(4)])
    curve = Nurbs(3, t, rng.uniform(-40, 40, (12, 3)), rng.uniform(0.5, 2.0, 12))
    edges = np.unique(np.concatenate(([0.0], curve.breakpoints(), [1.0])))
    u = np.unique(np.concatenate([np.linspace(a, b, 20) for a, b in zip(edges, edges[1:])]))
    spans = deboor.power_spans(curve.knots, curve._hom, curve.degree)
    ours = deboor.nurbs_arc_lengths(
        spans, u[:-1], u[1:], curves._REL_TOL, curves._MAX_DEPTH, curves._GL_X, curves._GL_W
    )
    ref = curve.arc_length_between(u[:-1], u[1:])
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=0)
    assert abs(float(np.sum(ours)) - curve.length) < 1e-11 * curve.length


def _random_rational(rng: np.random.Generator, p: int) -> tuple[np.ndarray, np.ndarray]:
    n_ctrl = int(rng.integers(p + 2, p + 9))
    inner = np.sort(rng.uniform(0, 1, n_ctrl - p - 1))
    t = np.concatenate([np.zeros(p + 1), inner, np.ones(p + 1)])
    w = rng.uniform(0.4, 2.5, (n_ctrl, 1))
    return t, np.hstack([rng.uniform(-30, 30, (n_ctrl, 3)) * w, w])


@pytest.mark.parametrize("compiled", [True, False])
def test_power_span_speed_derivative_is_the_quotient_rule(compiled):
    """_pspeed_d (the exact mapper's predictor): ‖C′‖ and d‖C′‖/du = C′·C″/‖C′‖ from the
    per-span polynomials, against the de Boor derivatives (scipy's BSpline without numba);
    the compiled kernel and its Python source alike."""
    if compiled and not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    fn = deboor._compiled("_pspeed_d") if compiled else deboor._PY["_pspeed_d"]
    rng = np.random.default_rng(31)
    for _trial in range(20):
        p = int(rng.integers(2, 6))
        t, hom = _random_rational(rng, p)
        starts, coef = deboor.power_spans(t, hom, p)
        u = rng.uniform(0, 1, 40)
        d = nurbs_derivatives(t, hom, p, u, 2)
        sp_ref = np.linalg.norm(d[1], axis=1)
        dsp_ref = np.einsum("ij,ij->i", d[1], d[2]) / sp_ref
        k = np.clip(np.searchsorted(starts, u, side="right") - 1, 0, len(starts) - 1)
        got = np.array([fn(coef, int(kk), float(uu - starts[kk])) for kk, uu in zip(k, u)])
        np.testing.assert_allclose(got[:, 0], sp_ref, rtol=1e-10)
        np.testing.assert_allclose(got[:, 1], dsp_ref, rtol=1e-8, atol=1e-8 * np.max(sp_ref))


def _batch_inputs(rng: np.random.Generator) -> tuple:
    """Three rational NURBS (degrees 2, 3, 5) with increasing arc-length ticks on each, as
    the exact mapper passes them to nurbs_arc_map_batch (the 6-point rule, halved to 1e-11)."""
    from cnc_emu.geometry import curves
    from cnc_emu.geometry.curves import Nurbs

    spans, runs, ncurves = [], [], []
    for p in (2, 3, 5):
        t, hom = _random_rational(rng, p)
        c = Nurbs(p, t, hom[:, :3] / hom[:, 3:], hom[:, 3])
        spans.append(deboor.power_spans(c.knots, c._hom, c.degree))
        runs.append(np.sort(rng.uniform(0, c.length, 150)))
        ncurves.append(c)
    gx, gw = np.polynomial.legendre.leggauss(6)
    args = (
        spans,
        np.ones(3),
        np.array([len(r) for r in runs], dtype=np.int64),
        np.zeros(3),
        np.zeros(3),
        np.concatenate(runs),
        curves._REL_TOL,
        curves._MAX_DEPTH,
        8,
        gx,
        gw,
        gx,
        gw,
    )
    return ncurves, runs, args


def test_batch_map_kernel_matches_its_python_source(monkeypatch):
    """The compiled arc-length map (with the small-step rule the exact mapper uses) gives
    its Python source's u and points, run uncompiled with the Python helpers."""
    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    from cnc_emu.interpolation import mappers

    _, _, args = _batch_inputs(np.random.default_rng(41))
    extra = (mappers._GL3_X, mappers._GL3_W, mappers._SMALL_STEP)
    u_c, xyz_c, r_c = deboor.nurbs_arc_map_batch(*args, *extra)
    for name in ("_pspeed_in", "_pspeed_d", "_padapt"):
        monkeypatch.setattr(deboor, name, deboor._PY[name])
    monkeypatch.setitem(deboor._COMPILED, "_batch_map_kernel", deboor._PY["_batch_map_kernel"])
    u_p, xyz_p, r_p = deboor.nurbs_arc_map_batch(*args, *extra)
    np.testing.assert_allclose(u_p, u_c, rtol=0, atol=1e-14)
    np.testing.assert_allclose(xyz_p, xyz_c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r_p, r_c, rtol=0, atol=1e-14)


def test_batch_map_small_step_rule_changes_nothing_but_round_off():
    """The 3-point rule on Newton steps ≤ 1 % of the predictor's interval (and as the first,
    stricter estimate of it) against the 6-point rule on every step: the same points to
    1e-11 mm, and both at the curves' arc length to 1e-9 mm, checked against scipy's BSpline."""
    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    from cnc_emu.interpolation import mappers

    ncurves, runs, args = _batch_inputs(np.random.default_rng(43))
    u_f, xyz_f, _ = deboor.nurbs_arc_map_batch(*args)  # the 6-point rule on every step
    u_s, xyz_s, _ = deboor.nurbs_arc_map_batch(
        *args, mappers._GL3_X, mappers._GL3_W, mappers._SMALL_STEP
    )
    assert np.max(np.abs(xyz_s - xyz_f)) < 1e-11
    cut = np.cumsum([len(r) for r in runs])[:-1]
    for c, s, u, xyz in zip(ncurves, runs, np.split(u_s, cut), np.split(xyz_s, cut)):
        err = c.arc_length_between(np.zeros_like(u), u) - s
        assert np.max(np.abs(err)) < 1e-9 * max(1.0, c.length)
        h = BSpline(c.knots, c._hom, c.degree)(u)
        assert np.max(np.abs(xyz - h[:, :3] / h[:, 3:])) < 1e-9


def test_one_call_nurbs_kernels_equal_the_two_step_forms():
    """nurbs_derivatives / nurbs_speed clamp and evaluate in one compiled call: the same values
    as clamping first and evaluating the B-spline, then the quotient rule."""
    if not deboor.HAVE_NUMBA:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(12)
    p, n_ctrl = 5, 14
    t = np.concatenate(
        [np.zeros(p + 1), np.sort(rng.uniform(0, 1, n_ctrl - p - 1)), np.ones(p + 1)]
    )
    hom = np.column_stack([rng.uniform(-5, 5, (n_ctrl, 3)), rng.uniform(0.5, 2.0, n_ctrl)])
    hom[:, :3] *= hom[:, 3:]
    u = np.concatenate([rng.uniform(-0.1, 1.1, 300), [0.0, 1.0, -0.0]])
    uc = deboor.clamp(u, 0.0, 1.0)
    two_step = deboor._compiled("_rational")(bspline_derivatives(t, hom, p, uc, 3))
    assert np.array_equal(nurbs_derivatives(t, hom, p, u, 3), two_step)
    speed = deboor._compiled("_speed_kernel")(t, hom, p, np.ascontiguousarray(uc))
    assert np.array_equal(deboor.nurbs_speed(t, hom, p, u), speed)
