"""Batched B-spline evaluation: value and derivatives of many parameters in one compiled pass.

For each parameter u the knot span is found by bisection and the non-zero basis functions and
their derivatives come from the triangular table of Piegl & Tiller (The NURBS Book, A2.3); the
curve derivatives are then the basis-weighted sums of the span's control points. One pass gives
every order at once (scipy's ``BSpline`` needs one call per derivative order, each of which finds
the span again). Compiled with numba when it is installed (``cache=True``: compiled once per
installation; numba is imported on first use); without numba :func:`bspline_derivatives` falls back
to scipy.
"""

from __future__ import annotations

import importlib.util
import math
import threading
from typing import Any

import numpy as np

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
_COMPILED: dict[str, Any] = {}


# called from other kernels: compiled first, in this order (each before its callers)
_HELPERS = (
    "_span",
    "_basis_table",
    "_speed_at",
    "_pspeed_in",
    "_pspeed_at",
    "_pspeed_d",
    "_padapt",
    "_kernel",
    "_rational",
    "_speed_kernel",
    "_clamped",
)
_LOCK = threading.Lock()  # the planner thread and the interpolation may compile at once


QUAD_ABS_TOL = 1e-12  # [mm per unit of parameter] the halving rule also accepts an interval whose
# halves agree to this: below it the difference is rounding noise (where the parametric speed is
# tiny, e.g. at repeated control points, 1e-11 relative was never met and a tick halved 2^40 times)


def _compiled(name: str) -> Any:
    """The numba-compiled kernel ``name`` (numba is imported on the first NURBS evaluation, not
    with the package; ``cache=True``: compiled once per installation). The helpers a kernel
    calls are compiled first and bound to their module names, where numba resolves them."""
    fn = _COMPILED.get(name)
    if fn is None:
        with _LOCK:
            fn = _COMPILED.get(name)
            if fn is not None:
                return fn
            from numba import njit

            for helper in _HELPERS:
                if helper not in _COMPILED:
                    globals()[helper] = njit(cache=True, nogil=True, error_model="numpy")(
                        _PY[helper]
                    )
                    _COMPILED[helper] = globals()[helper]
            fn = njit(cache=True, nogil=True, error_model="numpy")(_PY.get(name, globals()[name]))
            _COMPILED[name] = fn
    return fn


def _span(t: np.ndarray, nc: int, p: int, x: float) -> int:
    """Knot span k with t[k] <= x < t[k+1] (the last non-empty span at the right end)."""
    if x >= t[nc]:
        return nc - 1
    if x <= t[p]:
        return p
    lo, hi = p, nc
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if x < t[mid]:
            hi = mid
        else:
            lo = mid
    return lo


def _basis_table(
    t: np.ndarray,
    p: int,
    k: int,
    x: float,
    ndu: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
) -> None:
    """The basis functions and knot differences of span k at x into ``ndu`` (A2.2 / A2.3)."""
    ndu[0, 0] = 1.0
    for j in range(1, p + 1):
        left[j] = x - t[k + 1 - j]
        right[j] = t[k + j] - x
        saved = 0.0
        for r in range(j):
            ndu[j, r] = right[r + 1] + left[j - r]
            temp = ndu[r, j - 1] / ndu[j, r]
            ndu[r, j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j, j] = saved


def _kernel(t: np.ndarray, c: np.ndarray, p: int, u: np.ndarray, n: int) -> np.ndarray:
    m = u.shape[0]
    nc = c.shape[0]
    dim = c.shape[1]
    out = np.zeros((n + 1, m, dim))
    nd = min(n, p)
    ndu = np.empty((p + 1, p + 1))
    left = np.empty(p + 1)
    right = np.empty(p + 1)
    a = np.empty((2, p + 1))
    ders = np.empty((nd + 1, p + 1))
    for i in range(m):
        x = u[i]
        # knot span k with t[k] <= x < t[k+1] (the last non-empty span at the right end)
        k = _span(t, nc, p, x)
        _basis_table(t, p, k, x, ndu, left, right)  # basis functions and knot differences
        for j in range(p + 1):
            ders[0, j] = ndu[j, p]
        for r in range(p + 1):
            s1, s2 = 0, 1
            a[0, 0] = 1.0
            for kk in range(1, nd + 1):
                d = 0.0
                rk = r - kk
                pk = p - kk
                if r >= kk:
                    a[s2, 0] = a[s1, 0] / ndu[pk + 1, rk]
                    d = a[s2, 0] * ndu[rk, pk]
                j1 = 1 if rk >= -1 else -rk
                j2 = kk - 1 if r - 1 <= pk else p - r
                for j in range(j1, j2 + 1):
                    a[s2, j] = (a[s1, j] - a[s1, j - 1]) / ndu[pk + 1, rk + j]
                    d += a[s2, j] * ndu[rk + j, pk]
                if r <= pk:
                    a[s2, kk] = -a[s1, kk - 1] / ndu[pk + 1, r]
                    d += a[s2, kk] * ndu[r, pk]
                ders[kk, r] = d
                s1, s2 = s2, s1
        fac = float(p)
        for kk in range(1, nd + 1):
            for j in range(p + 1):
                ders[kk, j] *= fac
            fac *= p - kk
        for kk in range(nd + 1):
            for j in range(p + 1):
                w = ders[kk, j]
                row = k - p + j
                for q in range(dim):
                    out[kk, i, q] += w * c[row, q]
    return out


def _speed_at(
    t: np.ndarray,
    c: np.ndarray,
    p: int,
    x: float,
    ndu: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    d1: np.ndarray,
) -> float:
    """‖C′(x)‖ of a NURBS (homogeneous control points ``c`` (N, 4)) at one parameter.

    The same arithmetic, in the same order, as ``_kernel`` with n = 1, then ``_rational`` and
    ``np.linalg.norm``, so the result is bit-identical to that chain; without its temporaries
    and without the derivative table of the higher orders. ``ndu``, ``left``, ``right``, ``d1``:
    scratch arrays ((p+1, p+1), (p+1,) ×3).
    """
    nc = c.shape[0]
    k = _span(t, nc, p, x)
    _basis_table(t, p, k, x, ndu, left, right)
    # first derivatives of the basis (A2.3 with one order: the a-table rows are ±1/ndu)
    pk = p - 1
    for r in range(p + 1):
        d = 0.0
        if r >= 1:
            d = (1.0 / ndu[pk + 1, r - 1]) * ndu[r - 1, pk]
        if r <= pk:
            d += (-1.0 / ndu[pk + 1, r]) * ndu[r, pk]
        d1[r] = d * float(p)
    h0x = 0.0
    h0y = 0.0
    h0z = 0.0
    h0w = 0.0
    h1x = 0.0
    h1y = 0.0
    h1z = 0.0
    h1w = 0.0
    for j in range(p + 1):
        row = k - p + j
        w = ndu[j, p]
        h0x += w * c[row, 0]
        h0y += w * c[row, 1]
        h0z += w * c[row, 2]
        h0w += w * c[row, 3]
    for j in range(p + 1):
        row = k - p + j
        w = d1[j]
        h1x += w * c[row, 0]
        h1y += w * c[row, 1]
        h1z += w * c[row, 2]
        h1w += w * c[row, 3]
    gx = (h1x - h1w * (h0x / h0w)) / h0w
    gy = (h1y - h1w * (h0y / h0w)) / h0w
    gz = (h1z - h1w * (h0z / h0w)) / h0w
    return np.sqrt(gx * gx + gy * gy + gz * gz)


def _pspeed_at(starts: np.ndarray, coef: np.ndarray, x: float) -> float:
    """‖C′(x)‖ of a NURBS from its per-span Taylor polynomials (see :func:`power_spans`)."""
    ns = starts.shape[0]
    lo, hi = 0, ns
    while hi - lo > 1:  # the span with starts[k] <= x (the first one left of every start)
        mid = (lo + hi) // 2
        if x < starts[mid]:
            hi = mid
        else:
            lo = mid
    return _pspeed_in(coef, lo, x - starts[lo])


def _speed_kernel(t: np.ndarray, c: np.ndarray, p: int, u: np.ndarray) -> np.ndarray:
    """‖C′(u)‖ at every parameter of ``u`` (see ``_speed_at``)."""
    m = u.shape[0]
    out = np.empty(m)
    ndu = np.empty((p + 1, p + 1))
    left = np.empty(p + 1)
    right = np.empty(p + 1)
    d1 = np.empty(p + 1)
    for i in range(m):
        out[i] = _speed_at(t, c, p, u[i], ndu, left, right, d1)
    return out


def _newton_kernel(
    starts: np.ndarray,
    coef: np.ndarray,
    s0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    s: np.ndarray,
    u: np.ndarray,
    q: float,
    floor: float,
    max_newton: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
) -> np.ndarray:
    """Newton on S(u) = s for every tick (see :func:`nurbs_arc_newton`); ``u`` is updated."""
    m = u.shape[0]
    ng = gl_x.shape[0]
    for i in range(m):
        a = lo[i]
        b = hi[i]
        x = u[i]
        for _ in range(max_newton):
            half = (x - a) / 2.0
            mid = (a + x) / 2.0
            acc = 0.0
            for g in range(ng):
                acc += _pspeed_at(starts, coef, mid + half * gl_x[g]) * gl_w[g]
            f = s0[i] + half * acc - s[i]
            xn = x - f / _pspeed_at(starts, coef, x)
            x = min(max(xn, a), b)
            if not q * f * f > floor:
                break
        u[i] = x
    return u


def _gl_lengths_kernel(
    starts: np.ndarray,
    coef: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    rel_tol: float,
    max_depth: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
) -> np.ndarray:
    """Adaptive Gauss–Legendre arc length on each [a_i, b_i] (see :func:`nurbs_arc_lengths`)."""
    m = a.shape[0]
    ng = gl_x.shape[0]
    out = np.zeros(m)
    st_lo = np.empty(max_depth + 2)
    st_hi = np.empty(max_depth + 2)
    st_whole = np.empty(max_depth + 2)
    st_depth = np.empty(max_depth + 2, dtype=np.int64)
    for i in range(m):
        lo0, hi0 = a[i], b[i]
        if not hi0 > lo0:
            continue
        half = (hi0 - lo0) / 2.0
        mid = (lo0 + hi0) / 2.0
        acc = 0.0
        for g in range(ng):
            acc += _pspeed_at(starts, coef, mid + half * gl_x[g]) * gl_w[g]
        n = 0
        st_lo[0], st_hi[0], st_whole[0], st_depth[0] = lo0, hi0, half * acc, 0
        n = 1
        total = 0.0
        while n > 0:
            n -= 1
            lo, hi, whole, depth = st_lo[n], st_hi[n], st_whole[n], st_depth[n]
            if depth >= max_depth:
                total += whole
                continue
            mid = (lo + hi) / 2.0
            h = (mid - lo) / 2.0
            mm = (lo + mid) / 2.0
            acc = 0.0
            for g in range(ng):
                acc += _pspeed_at(starts, coef, mm + h * gl_x[g]) * gl_w[g]
            lv = h * acc
            h = (hi - mid) / 2.0
            mm = (mid + hi) / 2.0
            acc = 0.0
            for g in range(ng):
                acc += _pspeed_at(starts, coef, mm + h * gl_x[g]) * gl_w[g]
            rv = h * acc
            fine = lv + rv
            if abs(fine - whole) <= rel_tol * abs(fine) + QUAD_ABS_TOL * (hi - lo):
                total += fine
                continue
            st_lo[n], st_hi[n], st_whole[n], st_depth[n] = mid, hi, rv, depth + 1
            st_lo[n + 1], st_hi[n + 1], st_whole[n + 1], st_depth[n + 1] = lo, mid, lv, depth + 1
            n += 2
        out[i] = total
    return out


def _pspeed_in(coef: np.ndarray, k: int, tau: float) -> float:
    """‖C′‖ from span ``k``'s Taylor polynomial at ``tau`` past its start (Horner for the value
    and the first derivative; :func:`_pspeed_at` finds the span first)."""
    deg = coef.shape[1] - 1
    a0x = coef[k, deg, 0]
    a0y = coef[k, deg, 1]
    a0z = coef[k, deg, 2]
    a0w = coef[k, deg, 3]
    a1x = 0.0
    a1y = 0.0
    a1z = 0.0
    a1w = 0.0
    for j in range(deg - 1, -1, -1):
        a1x = a1x * tau + a0x
        a1y = a1y * tau + a0y
        a1z = a1z * tau + a0z
        a1w = a1w * tau + a0w
        a0x = a0x * tau + coef[k, j, 0]
        a0y = a0y * tau + coef[k, j, 1]
        a0z = a0z * tau + coef[k, j, 2]
        a0w = a0w * tau + coef[k, j, 3]
    gx = a1x - a1w * (a0x / a0w)
    gy = a1y - a1w * (a0y / a0w)
    gz = a1z - a1w * (a0z / a0w)
    return np.sqrt(gx * gx + gy * gy + gz * gz) / abs(a0w)


def _pspeed_d(coef: np.ndarray, k: int, tau: float) -> tuple[float, float]:
    """(‖C′‖, d‖C′‖/du) from span ``k``'s Taylor polynomial at ``tau`` past its start (Horner
    for the value and the first two derivatives of the homogeneous curve, then the quotient
    rule: C′ = (H′ − w′C)/w, C″ = (H″ − 2w′C′ − w″C)/w, d‖C′‖/du = C′·C″/‖C′‖)."""
    deg = coef.shape[1] - 1
    a0x = coef[k, deg, 0]
    a0y = coef[k, deg, 1]
    a0z = coef[k, deg, 2]
    a0w = coef[k, deg, 3]
    a1x = 0.0
    a1y = 0.0
    a1z = 0.0
    a1w = 0.0
    a2x = 0.0  # H″/2
    a2y = 0.0
    a2z = 0.0
    a2w = 0.0
    for j in range(deg - 1, -1, -1):
        a2x = a2x * tau + a1x
        a2y = a2y * tau + a1y
        a2z = a2z * tau + a1z
        a2w = a2w * tau + a1w
        a1x = a1x * tau + a0x
        a1y = a1y * tau + a0y
        a1z = a1z * tau + a0z
        a1w = a1w * tau + a0w
        a0x = a0x * tau + coef[k, j, 0]
        a0y = a0y * tau + coef[k, j, 1]
        a0z = a0z * tau + coef[k, j, 2]
        a0w = a0w * tau + coef[k, j, 3]
    cx = a0x / a0w
    cy = a0y / a0w
    cz = a0z / a0w
    d1x = (a1x - a1w * cx) / a0w
    d1y = (a1y - a1w * cy) / a0w
    d1z = (a1z - a1w * cz) / a0w
    d2x = 2.0 * (a2x - a1w * d1x - a2w * cx) / a0w
    d2y = 2.0 * (a2y - a1w * d1y - a2w * cy) / a0w
    d2z = 2.0 * (a2z - a1w * d1z - a2w * cz) / a0w
    sp = np.sqrt(d1x * d1x + d1y * d1y + d1z * d1z)
    if not sp > 0.0:
        return 0.0, 0.0
    return sp, (d1x * d2x + d1y * d2y + d1z * d2z) / sp


def _padapt(
    coef: np.ndarray,
    k: int,
    origin: float,
    lo0: float,
    hi0: float,
    rel_tol: float,
    max_depth: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
    st_lo: np.ndarray,
    st_hi: np.ndarray,
    st_whole: np.ndarray,
    st_depth: np.ndarray,
    c_x: np.ndarray,
    c_w: np.ndarray,
) -> float:
    """Adaptive Gauss–Legendre arc length on [lo0, hi0] inside span ``k`` (starting at
    ``origin``), by the halving rule of ``_gl_lengths_kernel``; ``st_*``: scratch stacks of
    max_depth + 2 entries. The first estimate of the whole interval is by the rule ``c_x``,
    ``c_w`` (``gl_*`` itself for the halving rule as it is; a coarser rule only makes the test
    of the first halves stricter, the value accepted is the ``gl_*`` rule's on the halves)."""
    if not hi0 > lo0:
        return 0.0
    ng = gl_x.shape[0]
    half = (hi0 - lo0) / 2.0
    mid = (lo0 + hi0) / 2.0
    acc = 0.0
    for g in range(c_x.shape[0]):
        acc += _pspeed_in(coef, k, mid + half * c_x[g] - origin) * c_w[g]
    st_lo[0], st_hi[0], st_whole[0], st_depth[0] = lo0, hi0, half * acc, 0
    n = 1
    total = 0.0
    while n > 0:
        n -= 1
        lo, hi, whole, depth = st_lo[n], st_hi[n], st_whole[n], st_depth[n]
        if depth >= max_depth:
            total += whole
            continue
        mid = (lo + hi) / 2.0
        h = (mid - lo) / 2.0
        mm = (lo + mid) / 2.0
        acc = 0.0
        for g in range(ng):
            acc += _pspeed_in(coef, k, mm + h * gl_x[g] - origin) * gl_w[g]
        lv = h * acc
        h = (hi - mid) / 2.0
        mm = (mid + hi) / 2.0
        acc = 0.0
        for g in range(ng):
            acc += _pspeed_in(coef, k, mm + h * gl_x[g] - origin) * gl_w[g]
        rv = h * acc
        fine = lv + rv
        if abs(fine - whole) <= rel_tol * abs(fine) + QUAD_ABS_TOL * (hi - lo):
            total += fine
            continue
        st_lo[n], st_hi[n], st_whole[n], st_depth[n] = mid, hi, rv, depth + 1
        st_lo[n + 1], st_hi[n + 1], st_whole[n + 1], st_depth[n + 1] = lo, mid, lv, depth + 1
        n += 2
    return total


def _batch_map_kernel(
    starts: np.ndarray,
    coef: np.ndarray,
    span_lo: np.ndarray,
    span_hi: np.ndarray,
    u_end: np.ndarray,
    tick_lo: np.ndarray,
    tick_hi: np.ndarray,
    ref_u: np.ndarray,
    ref_s: np.ndarray,
    ref_r: np.ndarray,
    s: np.ndarray,
    rel_tol: float,
    max_depth: int,
    max_newton: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
    nt_x: np.ndarray,
    nt_w: np.ndarray,
    sm_x: np.ndarray,
    sm_w: np.ndarray,
    small: float,
    out_u: np.ndarray,
    out_xyz: np.ndarray,
    out_r: np.ndarray,
) -> None:
    """u with S(u) = s, and the point there, for the ticks of many NURBS (see
    :func:`nurbs_arc_map_batch`)."""
    ng = nt_x.shape[0]
    nsm = sm_x.shape[0]
    st_lo = np.empty(max_depth + 2)
    st_hi = np.empty(max_depth + 2)
    st_whole = np.empty(max_depth + 2)
    st_depth = np.empty(max_depth + 2, dtype=np.int64)
    eps = 2.220446049250313e-16
    for g in range(span_lo.shape[0]):
        c_starts = starts[span_lo[g] : span_hi[g]]
        c_coef = coef[span_lo[g] : span_hi[g]]
        ns = c_starts.shape[0]
        x_ref = ref_u[g]
        s_ref = ref_s[g]
        r_ref = ref_r[g]  # S(x_ref) − s_ref as computed: the residual the tick before left
        k = 0  # the span of x_ref
        while k + 1 < ns and c_starts[k + 1] <= x_ref:
            k += 1
        for i in range(tick_lo[g], tick_hi[g]):
            si = s[i]
            x = x_ref
            tol = 4.0 * eps * max(1.0, abs(si))
            moved = False
            f = 0.0
            while (si - s_ref) - r_ref > tol:
                moved = True
                b = min(c_starts[k + 1], u_end[g]) if k + 1 < ns else u_end[g]
                ds = (si - s_ref) - r_ref
                # second-order predictor: u(s) ≈ x_ref + ds/σ − σ′·ds²/(2σ³), σ = ‖C′‖ at
                # x_ref (the first-order one where the second term is not small against it)
                sp, dsp = _pspeed_d(c_coef, k, x_ref - c_starts[k])
                if sp > 0.0:
                    step = ds / sp
                    corr = dsp * step * step / (2.0 * sp)
                    x = x_ref + (step - corr if abs(corr) <= 0.5 * step else step)
                else:
                    x = b
                x = min(max(x, x_ref), b)
                # the residual by the adaptive rule, then safeguarded Newton in [x_ref, b]:
                # each Newton step changes it by the fixed rule on the step (tiny: exact to
                # round-off), a bisection step (where C′ vanishes) by the adaptive rule
                f = (s_ref - si) + r_ref
                f += _padapt(
                    c_coef, k, c_starts[k], x_ref, x, rel_tol, max_depth, gl_x, gl_w,
                    st_lo, st_hi, st_whole, st_depth, sm_x, sm_w,
                )  # fmt: skip
                width = x - x_ref  # the predictor's interval (its quadrature checked above)
                lo_b = x_ref
                hi_b = b
                for _ in range(max_newton + 64):
                    if abs(f) <= tol or (f < 0.0 and x >= b):
                        break
                    if f < 0.0:
                        lo_b = x
                    else:
                        hi_b = x
                    sp = _pspeed_in(c_coef, k, x - c_starts[k])
                    xn = x - f / sp if sp > 0.0 else lo_b
                    if lo_b < xn < hi_b:
                        half = (xn - x) / 2.0
                        mid = (x + xn) / 2.0
                        acc = 0.0
                        if abs(xn - x) <= small * width:  # a step far inside the checked one
                            for q in range(nsm):
                                acc += (
                                    _pspeed_in(c_coef, k, mid + half * sm_x[q] - c_starts[k])
                                    * sm_w[q]
                                )
                        else:
                            for q in range(ng):
                                acc += (
                                    _pspeed_in(c_coef, k, mid + half * nt_x[q] - c_starts[k])
                                    * nt_w[q]
                                )
                        f += half * acc
                    else:
                        if f < 0.0 and hi_b == b and xn >= b:
                            xn = b  # past the span's end: its residual there says where
                        else:
                            xn = 0.5 * (lo_b + hi_b)
                            if xn == x or not lo_b < xn < hi_b:
                                break
                        d = _padapt(
                            c_coef, k, c_starts[k], min(x, xn), max(x, xn), rel_tol, max_depth,
                            gl_x, gl_w, st_lo, st_hi, st_whole, st_depth, gl_x, gl_w,
                        )  # fmt: skip
                        f += d if xn > x else -d
                    if xn == x:
                        break
                    x = xn
                if x >= b and f < -tol:  # the target lies in a later span
                    if k + 1 < ns and b < u_end[g]:
                        sb = s_ref + (
                            r_ref
                            + _padapt(
                                c_coef, k, c_starts[k], x_ref, b, rel_tol, max_depth, gl_x,
                                gl_w, st_lo, st_hi, st_whole, st_depth, gl_x, gl_w,
                            )
                        )  # fmt: skip
                        x_ref, s_ref, r_ref, k = b, sb, 0.0, k + 1
                        x = x_ref
                        continue
                    x = b  # the curve's end
                break
            out_u[i] = x
            x_ref = x
            # the next tick starts at x with the residual this one left under the tolerance,
            # kept apart from s (added to s, its rounding would add up along the curve;
            # dropped, the residuals would); where u did not move, its residual against this s
            r_ref = f if moved else (s_ref - si) + r_ref
            s_ref = si
            out_r[i] = r_ref
            # the point: the span's Taylor polynomial by Horner
            kk = k
            while kk + 1 < ns and c_starts[kk + 1] <= x:
                kk += 1
            tau = x - c_starts[kk]
            deg = c_coef.shape[1] - 1
            hx = c_coef[kk, deg, 0]
            hy = c_coef[kk, deg, 1]
            hz = c_coef[kk, deg, 2]
            hw = c_coef[kk, deg, 3]
            for j in range(deg - 1, -1, -1):
                hx = hx * tau + c_coef[kk, j, 0]
                hy = hy * tau + c_coef[kk, j, 1]
                hz = hz * tau + c_coef[kk, j, 2]
                hw = hw * tau + c_coef[kk, j, 3]
            out_xyz[i, 0] = hx / hw
            out_xyz[i, 1] = hy / hw
            out_xyz[i, 2] = hz / hw
            k = kk


def _rational(h: np.ndarray) -> np.ndarray:
    """Cartesian derivatives (n+1, m, 3) of a NURBS from its homogeneous ones (n+1, m, 4)."""
    n1, m = h.shape[0], h.shape[1]
    out = np.zeros((n1, m, 3))
    for i in range(m):
        w0 = h[0, i, 3]
        for q in range(3):
            c0 = h[0, i, q] / w0
            out[0, i, q] = c0
            if n1 > 1:
                c1 = (h[1, i, q] - h[1, i, 3] * c0) / w0
                out[1, i, q] = c1
                if n1 > 2:
                    c2 = (h[2, i, q] - 2.0 * h[1, i, 3] * c1 - h[2, i, 3] * c0) / w0
                    out[2, i, q] = c2
                    if n1 > 3:
                        out[3, i, q] = (
                            h[3, i, q]
                            - 3.0 * h[1, i, 3] * c2
                            - 3.0 * h[2, i, 3] * c1
                            - h[3, i, 3] * c0
                        ) / w0
    return out


def _clamped(u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``clamp(u, lo, hi)`` in a kernel (np.maximum, then np.minimum: NaN stays NaN)."""
    out = np.empty(u.shape[0])
    for i in range(u.shape[0]):
        x = u[i]
        if x < lo:
            x = lo
        if x > hi:
            x = hi
        out[i] = x
    return out


def _nurbs_kernel(t: np.ndarray, c: np.ndarray, p: int, u: np.ndarray, n: int) -> np.ndarray:
    """:func:`nurbs_derivatives` in one compiled call: clamp, ``_kernel``, ``_rational``."""
    return _rational(_kernel(t, c, p, _clamped(u, t[0], t[t.shape[0] - 1]), n))


def _nurbs_speed_kernel(t: np.ndarray, c: np.ndarray, p: int, u: np.ndarray) -> np.ndarray:
    """:func:`nurbs_speed` in one compiled call: clamp, then ``_speed_kernel``."""
    return _speed_kernel(t, c, p, _clamped(u, t[0], t[t.shape[0] - 1]))


def _as_f64(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def nurbs_derivatives(
    knots: np.ndarray, hom: np.ndarray, degree: int, u: np.ndarray, n: int = 3
) -> np.ndarray:
    """(n+1, m, 3): a NURBS (homogeneous control points ``hom`` (N, 4): x·w, y·w, z·w, w) and
    its first ``n`` (≤ 3) derivatives at ``u``, by the quotient rule on
    :func:`bspline_derivatives` (compiled: one call for both, the same float operations)."""
    if HAVE_NUMBA:
        uu = _as_f64(np.asarray(u, dtype=float).reshape(-1))
        return _compiled("_nurbs_kernel")(_as_f64(knots), _as_f64(hom), int(degree), uu, int(n))
    h = bspline_derivatives(knots, hom, degree, u, n)
    out = np.zeros((n + 1, h.shape[1], 3))
    W = h[:, :, 3:4]
    A = h[:, :, :3]
    out[0] = A[0] / W[0]
    if n >= 1:
        out[1] = (A[1] - W[1] * out[0]) / W[0]
    if n >= 2:
        out[2] = (A[2] - 2 * W[1] * out[1] - W[2] * out[0]) / W[0]
    if n >= 3:
        out[3] = (A[3] - 3 * W[1] * out[2] - 3 * W[2] * out[1] - W[3] * out[0]) / W[0]
    return out


def clamp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``np.clip(x, lo, hi)`` as two ufunc calls, without np.clip's Python-level dispatch (the
    path build calls it tens of thousands of times on a handful of values)."""
    return np.minimum(np.maximum(x, lo), hi)


def nurbs_speed(knots: np.ndarray, hom: np.ndarray, degree: int, u: np.ndarray) -> np.ndarray:
    """(m,): ‖C′(u)‖ of a NURBS (homogeneous control points ``hom`` (N, 4)) at ``u`` (clamped to
    the knot range), bit-identical to the norm of :func:`nurbs_derivatives` (…, 1)[1]."""
    t = np.ascontiguousarray(knots, dtype=float)
    if HAVE_NUMBA:
        uu = _as_f64(np.asarray(u, dtype=float).reshape(-1))  # clamped in the kernel
        return _compiled("_nurbs_speed_kernel")(t, _as_f64(hom), int(degree), uu)
    uu = np.ascontiguousarray(clamp(np.asarray(u, dtype=float).reshape(-1), t[0], t[-1]))
    return np.linalg.norm(nurbs_derivatives(t, hom, degree, uu, 1)[1], axis=1)


def power_spans(knots: np.ndarray, hom: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(starts (k,), coef (k, degree+1, 4)): a NURBS' homogeneous curve as one Taylor polynomial
    per knot span, Σ_j coef[i, j]·(u − starts[i])^j on [starts[i], starts[i+1]).

    The coefficients are the exact de Boor derivatives at each span's start over j!; the kernels
    of the exact mapper evaluate the speed from them by Horner (one division instead of the
    basis recursion's dozen), equal to the de Boor speed to round-off.
    """
    t = np.ascontiguousarray(knots, dtype=float)
    p = int(degree)
    inner = t[p : len(t) - p - 1]  # non-decreasing: its distinct values, as np.unique's
    keep = np.empty(len(inner), dtype=bool)
    keep[0] = True
    np.not_equal(inner[1:], inner[:-1], out=keep[1:])
    starts = np.ascontiguousarray(inner[keep])
    if HAVE_NUMBA:  # bspline_derivatives' kernel without its clip (the starts are knots)
        c = np.ascontiguousarray(hom, dtype=float)
        d = _compiled("_kernel")(t, c, p, starts, p)
    else:
        d = bspline_derivatives(t, hom, p, starts, p)  # (p+1, k, 4): right limits at the starts
    coef = np.ascontiguousarray(np.transpose(d, (1, 0, 2)) / _factorials(p)[None, :, None])
    return starts, coef


_FACTORIALS: dict[int, np.ndarray] = {}


def _factorials(p: int) -> np.ndarray:
    """(p+1,): 0!, 1!, …, p! as floats (kept per degree)."""
    out = _FACTORIALS.get(p)
    if out is None:
        out = np.array([math.factorial(j) for j in range(p + 1)], dtype=float)
        _FACTORIALS[p] = out
    return out


def nurbs_arc_newton(
    spans: tuple[np.ndarray, np.ndarray],
    s0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    s: np.ndarray,
    u: np.ndarray,
    q: float,
    floor: float,
    max_newton: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
) -> np.ndarray | None:
    """Newton on the arc-length equation of a NURBS, every tick in one compiled pass.

    ``spans``: :func:`power_spans` of the curve (its speed from per-span polynomials).
    For tick i: S(u) = s0[i] + ∫_{lo[i]}^{u} ‖C′‖ (Gauss–Legendre nodes ``gl_x`` and weights
    ``gl_w`` on [-1, 1]); from ``u[i]``, ``u ← clip(u − (S(u) − s[i]) / ‖C′(u)‖, lo[i], hi[i])``
    until ``q·f² ≤ floor`` (f the residual before the step) or ``max_newton`` steps. Returns the
    updated ``u``, or None without numba (the caller then runs its array version).
    """
    if not HAVE_NUMBA:
        return None
    f64 = np.float64
    starts, coef = spans
    return _compiled("_newton_kernel")(
        starts,
        coef,
        np.ascontiguousarray(s0, dtype=f64),
        np.ascontiguousarray(lo, dtype=f64),
        np.ascontiguousarray(hi, dtype=f64),
        np.ascontiguousarray(s, dtype=f64),
        np.array(u, dtype=f64),
        float(q),
        float(floor),
        int(max_newton),
        np.ascontiguousarray(gl_x, dtype=f64),
        np.ascontiguousarray(gl_w, dtype=f64),
    )


def nurbs_arc_lengths(
    spans: tuple[np.ndarray, np.ndarray],
    a: np.ndarray,
    b: np.ndarray,
    rel_tol: float,
    max_depth: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
) -> np.ndarray | None:
    """Arc length of a NURBS on each [a_i, b_i] (a_i ≤ b_i, no knot strictly inside), compiled.

    ``spans``: :func:`power_spans` of the curve.
    Adaptive Gauss–Legendre (nodes ``gl_x``, weights ``gl_w`` on [-1, 1]) by halving, as
    ``cnc_emu.geometry.curves``' adaptive quadrature: an interval is accepted once its halves
    agree with it to ``rel_tol`` (relative), at most ``max_depth`` halvings. None without numba.
    """
    if not HAVE_NUMBA:
        return None
    f64 = np.float64
    starts, coef = spans
    return _compiled("_gl_lengths_kernel")(
        starts,
        coef,
        np.ascontiguousarray(a, dtype=f64).reshape(-1),
        np.ascontiguousarray(b, dtype=f64).reshape(-1),
        float(rel_tol),
        int(max_depth),
        np.ascontiguousarray(gl_x, dtype=f64),
        np.ascontiguousarray(gl_w, dtype=f64),
    )


def nurbs_arc_map_batch(
    spans: list[tuple[np.ndarray, np.ndarray]],
    u_end: np.ndarray,
    counts: np.ndarray,
    ref_u: np.ndarray,
    ref_s: np.ndarray,
    s: np.ndarray,
    rel_tol: float,
    max_depth: int,
    max_newton: int,
    gl_x: np.ndarray,
    gl_w: np.ndarray,
    nt_x: np.ndarray,
    nt_w: np.ndarray,
    sm_x: np.ndarray | None = None,
    sm_w: np.ndarray | None = None,
    small: float = 0.0,
    ref_r: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(u, points (m, 3), residuals (m,)): the arc-length inverse of many NURBS at once, in
    one compiled pass.

    Curve g (its :func:`power_spans` ``spans[g]``, its piece ends at ``u_end[g]``) has the next
    ``counts[g]`` ticks of ``s`` (local arc lengths, non-decreasing), measured from the
    reference parameter ``ref_u[g]`` at arc length ``ref_s[g]`` (its start, or the tick before).
    Tick by tick, from the one before: a second-order predictor of u(s) (‖C′‖ and its
    derivative at the tick before), the residual S(u) − s there by the adaptive quadrature of
    ``gl_*`` (``rel_tol``, ``max_depth``: halved until the halves agree; the whole interval's
    first estimate by the ``sm_*`` rule, which only makes that first test stricter), then
    Newton steps, each adding the integral over the step by the ``nt_*`` Gauss–Legendre rule,
    or by the ``sm_*`` rule when the step is at most ``small`` times the predictor's interval
    (its error is then far below round-off), until the residual is at round-off; a knot span is
    crossed at its exact arc length. The point is the span's Taylor polynomial at u. ``sm_*``
    defaults to ``nt_*`` and ``small`` to 0 (the fixed rule for every step).
    The residual S(u) − s that Newton leaves under its tolerance (≤ 4 ulp of s) is returned per
    tick and carried into the next tick apart from s, so that it does not add up along the
    curve; ``ref_r[g]`` is the one at ``ref_u[g]`` (0 by default: a curve's start, or a tick
    whose residual is not known).
    None without numba.
    """
    if not HAVE_NUMBA:
        return None
    f64 = np.float64
    deg = max(c.shape[1] for _, c in spans)
    sizes = np.array([len(st) for st, _ in spans], dtype=np.int64)
    span_hi = np.cumsum(sizes)
    starts = np.concatenate([st for st, _ in spans])
    coef = np.zeros((int(span_hi[-1]), deg, 4))
    for (_, c), hi, n in zip(spans, span_hi, sizes, strict=True):
        coef[hi - n : hi, : c.shape[1]] = c  # zero higher coefficients: the same Horner values
    tick_hi = np.cumsum(np.asarray(counts, dtype=np.int64))
    m = int(tick_hi[-1])
    out_u = np.empty(m)
    out_xyz = np.empty((m, 3))
    out_r = np.empty(m)
    _compiled("_batch_map_kernel")(
        starts,
        coef,
        span_hi - sizes,
        span_hi,
        np.ascontiguousarray(u_end, dtype=f64),
        tick_hi - np.asarray(counts, dtype=np.int64),
        tick_hi,
        np.ascontiguousarray(ref_u, dtype=f64),
        np.ascontiguousarray(ref_s, dtype=f64),
        np.zeros(len(spans)) if ref_r is None else np.ascontiguousarray(ref_r, dtype=f64),
        np.ascontiguousarray(s, dtype=f64),
        float(rel_tol),
        int(max_depth),
        int(max_newton),
        np.ascontiguousarray(gl_x, dtype=f64),
        np.ascontiguousarray(gl_w, dtype=f64),
        np.ascontiguousarray(nt_x, dtype=f64),
        np.ascontiguousarray(nt_w, dtype=f64),
        np.ascontiguousarray(nt_x if sm_x is None else sm_x, dtype=f64),
        np.ascontiguousarray(nt_w if sm_w is None else sm_w, dtype=f64),
        float(small),
        out_u,
        out_xyz,
        out_r,
    )
    return out_u, out_xyz, out_r


def bspline_derivatives(
    knots: np.ndarray, coeffs: np.ndarray, degree: int, u: np.ndarray, n: int = 3
) -> np.ndarray:
    """(n+1, m, dim): the B-spline with ``knots``, ``coeffs`` (N, dim) and ``degree`` and its
    first ``n`` derivatives at the parameters ``u`` (clamped to the knot range); orders above the
    degree are zero."""
    t = np.ascontiguousarray(knots, dtype=float)
    c = np.ascontiguousarray(coeffs, dtype=float)
    uu = np.ascontiguousarray(clamp(np.asarray(u, dtype=float).reshape(-1), t[0], t[-1]))
    if HAVE_NUMBA:
        return _compiled("_kernel")(t, c, int(degree), uu, int(n))
    from scipy.interpolate import BSpline

    spl = BSpline(t, c, int(degree), extrapolate=False)
    out = np.zeros((n + 1, len(uu), c.shape[1]))
    for k in range(min(n, degree) + 1):
        out[k] = (spl if k == 0 else spl.derivative(k))(uu)
    return out


def _polyline_kernel(x: np.ndarray, seg: np.ndarray, pts: np.ndarray, reach: int) -> np.ndarray:
    """Distance of each point x[i] to the polyline ``pts``, over its interval seg[i] and the
    ``reach`` intervals either side (clipped to the polyline): the float operations of
    ``curves.segment_distances``, then the minimum. Its dot products are numpy's ``einsum`` over
    three components, which sums (x + z) + y (SIMD pairs); so do these, to give the same bits."""
    n = x.shape[0]
    last = pts.shape[0] - 2
    out = np.empty(n)
    for i in range(n):
        best = 0.0
        for off in range(-reach, reach + 1):
            k = seg[i] + off
            if k < 0:
                k = 0
            elif k > last:
                k = last
            ab0 = pts[k + 1, 0] - pts[k, 0]
            ab1 = pts[k + 1, 1] - pts[k, 1]
            ab2 = pts[k + 1, 2] - pts[k, 2]
            ap0 = x[i, 0] - pts[k, 0]
            ap1 = x[i, 1] - pts[k, 1]
            ap2 = x[i, 2] - pts[k, 2]
            den = (ab0 * ab0 + ab2 * ab2) + ab1 * ab1
            num = (ap0 * ab0 + ap2 * ab2) + ap1 * ab1
            t = num / den if den > 0.0 else 0.0
            if t < 0.0:
                t = 0.0
            if t > 1.0:
                t = 1.0
            d0 = ap0 - t * ab0
            d1 = ap1 - t * ab1
            d2 = ap2 - t * ab2
            d = math.sqrt((d0 * d0 + d2 * d2) + d1 * d1)
            if off == -reach or d < best:
                best = d
        out[i] = best
    return out


def polyline_distances(
    x: np.ndarray, seg: np.ndarray, pts: np.ndarray, reach: int = 2
) -> np.ndarray | None:
    """(m,): distance of the points ``x`` (m, 3) to the polyline ``pts`` (n+1, 3), each over its
    interval ``seg`` and the ``reach`` intervals either side (clipped), compiled; None without
    numba (the caller's numpy form is the reference)."""
    if not HAVE_NUMBA:
        return None
    return _compiled("_polyline_kernel")(
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(seg, dtype=np.int64),
        np.ascontiguousarray(pts, dtype=float),
        int(reach),
    )


def _normal_kernel(
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, rhs: np.ndarray, nc: int, nb: int
) -> tuple[np.ndarray, np.ndarray]:
    """The inner columns 1..nc-2 of a CSR design matrix B: BᵢᵀBᵢ in upper banded storage
    (ab[nb - (k - j), k] = A[j, k]) and Bᵢᵀ·rhs, each entry summed over the rows in order from
    0.0 (as scipy's sparse products do)."""
    m = nc - 2
    ab = np.zeros((nb + 1, m))
    btr = np.zeros((m, rhs.shape[1]))
    for i in range(indptr.shape[0] - 1):
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            if j < 1 or j > m:
                continue
            bj = data[p]
            for q in range(indptr[i], indptr[i + 1]):
                k = indices[q]
                if k < j or k > m or k - j > nb:
                    continue
                ab[nb - (k - j), k - 1] += bj * data[q]
            for c in range(rhs.shape[1]):
                btr[j - 1, c] += bj * rhs[i, c]
    return ab, btr


def design_normal_equations(
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, rhs: np.ndarray, nc: int, nb: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """(banded BᵢᵀBᵢ (nb+1, nc-2), Bᵢᵀ·rhs (nc-2, d)) of a CSR design matrix with ``nc`` columns
    (Bᵢ: its inner columns, band ``nb`` at least its own), compiled; None without numba (the
    caller's sparse products are the reference)."""
    if not HAVE_NUMBA:
        return None
    return _compiled("_normal_kernel")(
        np.ascontiguousarray(indptr, dtype=np.int64),
        np.ascontiguousarray(indices, dtype=np.int64),
        np.ascontiguousarray(data, dtype=float),
        np.ascontiguousarray(rhs, dtype=float),
        int(nc),
        int(nb),
    )


def _penalty_kernel(
    btb: np.ndarray,
    btr: np.ndarray,
    w: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    nc: int,
    nb: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The penalized normal equations of ``compress._Fitter.solve``: banded BᵀB + DᵀWD and
    Bᵀr + DᵀW·d (D: the stencil ``c`` on the nc coefficients, rows weighted by ``w``), with the
    numpy form's float operations in its order."""
    m = c.shape[0]
    nw = w.shape[0]
    full = np.zeros((nb + 1, nc))  # DᵀWD on all coefficients, banded
    for k in range(m):
        for q in range(m - k):
            cq, cqk = c[q], c[q + k]
            for r in range(nw):
                full[nb - k, q + k + r] += w[r] * cq * cqk
    ab = np.empty_like(btb)
    for i in range(nb + 1):
        for j in range(nc - 2):
            ab[i, j] = btb[i, j] + full[i, j + 1]
    b = btr.copy()
    for q in range(m):
        r0 = max(0, 1 - q)
        r1 = min(nw, nc - 1 - q)
        for r in range(r0, r1):
            for col in range(b.shape[1]):
                b[r + q - 1, col] += c[q] * (w[r] * d[r, col])
    return ab, b


def penalty_system(
    btb: np.ndarray,
    btr: np.ndarray,
    w: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    nc: int,
    nb: int,
) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_penalty_kernel` compiled; None without numba (the caller's numpy form is the
    reference)."""
    if not HAVE_NUMBA:
        return None
    return _compiled("_penalty_kernel")(
        _as_f64(btb), _as_f64(btr), _as_f64(w), _as_f64(c), _as_f64(d), int(nc), int(nb)
    )


_KERNELS = (
    "_kernel",
    "_rational",
    "_clamped",
    "_span",
    "_basis_table",
    "_speed_at",
    "_pspeed_at",
    "_speed_kernel",
    "_newton_kernel",
    "_gl_lengths_kernel",
    "_pspeed_in",
    "_pspeed_d",
    "_padapt",
    "_batch_map_kernel",
)
_PY = {name: globals()[name] for name in _KERNELS}  # the Python sources of the kernels
