"""One curve protocol for lines, helical arcs and NURBS.

Every curve answers, for a numpy array of its own parameter values ``u``: position and the 1st–3rd
derivatives with respect to ``u`` (``derivatives``), curvature, arc length between parameters
(adaptive Gauss–Legendre, relative error ≤ 1e-9), the inverse map arc length → parameter, and its
parameter interval. Lines and arcs are parametrized by arc length (``u ∈ [0, L]``); NURBS by their
knots normalized to ``[0, 1]``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from cnc_emu.errors import GeometryError
from cnc_emu.geometry.deboor import clamp, nurbs_derivatives, nurbs_speed

ArrayLike = float | Sequence[float] | np.ndarray

# Gauss–Legendre rules on [-1, 1]; 10 points integrate degree-19 polynomials exactly.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_GL5_X, _GL5_W = np.polynomial.legendre.leggauss(5)  # the error estimate of the 10-point rule
_GL_X15 = np.concatenate((_GL_X, _GL5_X))
_REL_TOL = 1e-11  # per-interval acceptance (well under the 1e-9 contract)
_MAX_DEPTH = 40
_ABS_TOL = 1e-12  # [mm] per unit of parameter: below it the rules' difference is rounding noise
# (a 5e-5 mm corner blend 17 mm from the origin never met _REL_TOL and was halved 2^n times)
_MAX_ACTIVE = 1 << 16  # intervals still refined at most (beyond: their 10-point values stand)


def _as_u(u: ArrayLike) -> np.ndarray:
    return np.atleast_1d(np.asarray(u, dtype=float))


class Curve(ABC):
    """The curve protocol (see module docstring)."""

    _LENGTH_GRID_PER_SPAN = 32  # arc-length table nodes per smooth span (u_at_length's start)

    @property
    @abstractmethod
    def interval(self) -> tuple[float, float]:
        """Parameter interval (u0, u1)."""

    @abstractmethod
    def derivatives(self, u: ArrayLike, n: int = 3) -> list[np.ndarray]:
        """[C, C', …, C^(n)] at ``u``, each of shape (len(u), 3)."""

    def __call__(self, u: ArrayLike, order: int = 0) -> np.ndarray:
        return self.derivatives(u, order)[order]

    def breakpoints(self) -> np.ndarray:
        """Inner parameter values where the curve loses smoothness (NURBS knots)."""
        return np.zeros(0)

    # -- derived quantities -------------------------------------------------------------------
    def speed(self, u: ArrayLike) -> np.ndarray:
        """‖C′(u)‖."""
        return np.linalg.norm(self.derivatives(u, 1)[1], axis=1)

    def curvature(self, u: ArrayLike) -> np.ndarray:
        """κ(u) = ‖C′ × C″‖ / ‖C′‖³."""
        _, d1, d2 = self.derivatives(u, 2)
        sp = np.linalg.norm(d1, axis=1)
        cr = np.linalg.norm(np.cross(d1, d2), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            k = cr / sp**3
        return np.where(sp > 0, k, 0.0)

    @property
    def start(self) -> np.ndarray:
        return self(self.interval[0])[0]

    @property
    def end(self) -> np.ndarray:
        return self(self.interval[1])[0]

    def tangent(self, u: ArrayLike) -> np.ndarray:
        d1 = self.derivatives(u, 1)[1]
        return d1 / np.linalg.norm(d1, axis=1, keepdims=True)

    def start_tangent(self) -> np.ndarray:
        return self.tangent(self.interval[0])[0]

    def end_tangent(self) -> np.ndarray:
        return self.tangent(self.interval[1])[0]

    # -- arc length -----------------------------------------------------------------------------
    def arc_length_between(self, ua: ArrayLike, ub: ArrayLike) -> np.ndarray:
        """Arc length from ua[i] to ub[i] for every i (signed: negative where ub < ua)."""
        a = _as_u(ua)
        b = _as_u(ub)
        a, b = np.broadcast_arrays(a, b)
        lo = np.minimum(a, b)
        hi = np.maximum(a, b)
        out = _adaptive_gl(self.speed, lo.ravel(), hi.ravel(), self.breakpoints())
        return np.where(b >= a, 1.0, -1.0) * out.reshape(a.shape)

    def arc_length(self, ua: float | None = None, ub: float | None = None) -> float:
        """Arc length between two parameters (default: the whole curve)."""
        u0, u1 = self.interval
        return float(self.arc_length_between(u0 if ua is None else ua, u1 if ub is None else ub)[0])

    @property
    def length(self) -> float:
        cached = self.__dict__.get("_length")
        if cached is None:
            cached = self.arc_length()
            self.__dict__["_length"] = cached
        return cached

    def arc_length_table(self, u: ArrayLike) -> np.ndarray:
        """Cumulative arc length from u0 at each (sorted) parameter value."""
        uu = _as_u(u)
        starts = np.concatenate(([self.interval[0]], uu[:-1]))
        return np.cumsum(self.arc_length_between(starts, uu))

    def _length_grid(self) -> tuple[np.ndarray, np.ndarray]:
        grid = self.__dict__.get("_grid")
        if grid is None:
            u0, u1 = self.interval
            edges = np.unique(np.concatenate(([u0], self.breakpoints(), [u1])))
            per = self._LENGTH_GRID_PER_SPAN
            pieces = [
                np.linspace(edges[i], edges[i + 1], per, endpoint=False)
                for i in range(len(edges) - 1)
            ]
            ug = np.concatenate(pieces + [np.array([u1])])
            sg = self.arc_length_table(ug)
            grid = (ug, sg)
            self.__dict__["_grid"] = grid
        return grid

    def u_at_length(self, s: ArrayLike) -> np.ndarray:
        """Parameter u with arc length s from u0 (clamped to [0, length]); exact to ~1e-12 mm."""
        ug, sg = self._length_grid()
        ss = clamp(_as_u(s), 0.0, sg[-1])
        k = clamp(np.searchsorted(sg, ss, side="right") - 1, 0, len(ug) - 2)
        lo, hi = ug[k], ug[k + 1]
        s_lo = sg[k]
        seg = np.maximum(sg[k + 1] - s_lo, 1e-300)
        u = lo + (hi - lo) * (ss - s_lo) / seg
        for _ in range(30):
            f = s_lo + _adaptive_gl(self.speed, lo, u, np.zeros(0)) - ss
            sp = self.speed(u)
            step = f / np.maximum(sp, 1e-300)
            un = u - step
            # keep inside the bracket; fall back to bisection where Newton leaves it
            bad = (un < lo) | (un > hi) | ~np.isfinite(un)
            mid = np.where(f > 0, (lo + u) / 2, (u + hi) / 2)
            hi = np.where(f > 0, u, hi)
            lo_new = np.where(f <= 0, u, lo)
            s_lo = np.where(f <= 0, f + ss, s_lo)
            lo = lo_new
            un = np.where(bad, mid, un)
            if np.all(np.abs(un - u) <= 1e-15 * np.maximum(1.0, np.abs(u))):
                u = un
                break
            u = un
        return u


def s_derivatives(d: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C_s, C_ss, C_sss) from [C, C', C'', C'''] with respect to the curve parameter."""
    _, d1, d2, d3 = d
    sig = np.linalg.norm(d1, axis=1)
    sig = np.maximum(sig, 1e-300)
    us = 1.0 / sig
    sp = np.sum(d1 * d2, axis=1) / sig  # σ'
    spp = (np.sum(d2 * d2, axis=1) + np.sum(d1 * d3, axis=1)) / sig - sp * sp / sig
    uss = -sp / sig**3
    usss = us * (-spp / sig**3 + 3.0 * sp * sp / sig**4)
    c1 = d1 * us[:, None]
    c2 = d2 * (us * us)[:, None] + d1 * uss[:, None]
    c3 = d3 * (us**3)[:, None] + 3.0 * d2 * (us * uss)[:, None] + d1 * usss[:, None]
    return c1, c2, c3


def segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[mm] distance of points ``p`` (..., d) to the segments ``a``–``b`` (..., d, broadcast).

    A degenerate segment (a = b) is a point. The one point-to-segment distance of the package:
    corner blends and fitted splines (geometry), contour and chord error (telemetry).
    """
    ab = b - a
    ap = p - a
    den = np.einsum("...i,...i->...", ab, ab)
    num = np.einsum("...i,...i->...", ap, ab)
    num, den = np.broadcast_arrays(num, den)
    t = np.divide(num, den, out=np.zeros(num.shape), where=den > 0.0)
    np.maximum(t, 0.0, out=t)
    np.minimum(t, 1.0, out=t)
    d = ap - t[..., None] * ab
    return np.sqrt(np.einsum("...i,...i->...", d, d))


def _gl_pair(speed, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """10- and 5-point Gauss–Legendre on each [a_i, b_i], the speed evaluated in one call."""
    half = (b - a) / 2.0
    mid = (a + b) / 2.0
    x = mid[:, None] + half[:, None] * _GL_X15[None, :]
    f = speed(x.ravel()).reshape(x.shape)
    return half * (f[:, :10] @ _GL_W), half * (f[:, 10:] @ _GL5_W)


def _adaptive_gl(speed, a: np.ndarray, b: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """Adaptive Gauss–Legendre of ``speed`` over many intervals at once: the 10-point rule where
    the 5-point one agrees with it to ``_REL_TOL`` (its error is far below that difference),
    halving the other intervals."""
    n = len(a)
    out = np.zeros(n)
    idx = np.arange(n)
    lo, hi = a.astype(float), b.astype(float)
    if len(breaks):
        # split every interval at the (sorted) inner breakpoints it contains
        breaks = np.sort(np.asarray(breaks, dtype=float))
        first = np.searchsorted(breaks, lo, side="right")  # breaks[first:last] in (lo, hi)
        inner = np.maximum(np.searchsorted(breaks, hi, side="left") - first, 0)
        if np.any(inner):
            pieces = inner + 1
            start = np.cumsum(pieces) - pieces  # each interval's first piece
            k = np.arange(int(np.sum(pieces))) - np.repeat(start, pieces)  # piece in interval
            owner = np.repeat(np.arange(n), pieces)
            nb = np.repeat(inner, pieces)
            at = np.repeat(first, pieces) + k
            lo_p = np.where(k == 0, lo[owner], breaks[clamp(at - 1, 0, len(breaks) - 1)])
            hi_p = np.where(k == nb, hi[owner], breaks[clamp(at, 0, len(breaks) - 1)])
            lo, hi, idx = lo_p, hi_p, idx[owner]
    keep = hi > lo
    lo, hi, idx = lo[keep], hi[keep], idx[keep]
    for depth in range(_MAX_DEPTH):
        if len(lo) == 0:
            break
        g10, g5 = _gl_pair(speed, lo, hi)
        ok = np.abs(g10 - g5) <= _REL_TOL * np.abs(g10) + _ABS_TOL * (hi - lo)
        if depth == 0:  # onto zeros: bincount sums in the same order as np.add.at, faster
            out = np.bincount(idx[ok], weights=g10[ok], minlength=n).astype(float, copy=False)
        else:
            np.add.at(out, idx[ok], g10[ok])
        nok = ~ok
        if np.count_nonzero(nok) > _MAX_ACTIVE + 64 * n:  # no convergence: keep what is there
            np.add.at(out, idx[nok], g10[nok])
            lo = lo[:0]
            break
        lo, hi, idx = lo[nok], hi[nok], idx[nok]
        if len(lo) == 0:
            break
        mid = (lo + hi) / 2.0
        lo, hi, idx = (
            np.concatenate([lo, mid]),
            np.concatenate([mid, hi]),
            np.concatenate([idx, idx]),
        )
    if len(lo):
        np.add.at(out, idx, _gl_pair(speed, lo, hi)[0])
    return out


def _vec(p: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    v = np.array(p, dtype=float).reshape(-1)
    if v.shape != (3,) or not math.isfinite(v[0] + v[1] + v[2]):
        raise GeometryError(f"{name} must be 3 finite numbers, got {p!r}")
    return v


class Line(Curve):
    """Straight segment parametrized by arc length u ∈ [0, L]."""

    def __init__(self, start: Sequence[float], end: Sequence[float]) -> None:
        self.p0 = _vec(start, "start")
        self.p1 = _vec(end, "end")
        d = self.p1 - self.p0
        self._len = math.sqrt(float(d @ d))
        if self._len <= 0:
            raise GeometryError("zero-length line")
        self.direction = d / self._len
        self.__dict__["_length"] = self._len

    @property
    def interval(self) -> tuple[float, float]:
        return (0.0, self._len)

    def derivatives(self, u: ArrayLike, n: int = 3) -> list[np.ndarray]:
        uu = _as_u(u)
        out = [self.p0[None, :] + uu[:, None] * self.direction[None, :]]
        if n >= 1:
            out.append(np.broadcast_to(self.direction, (len(uu), 3)).copy())
        for _ in range(2, n + 1):
            out.append(np.zeros((len(uu), 3)))
        return out

    def arc_length_between(self, ua: ArrayLike, ub: ArrayLike) -> np.ndarray:
        return _as_u(ub) - _as_u(ua)

    def u_at_length(self, s: ArrayLike) -> np.ndarray:
        return clamp(_as_u(s), 0.0, self._len)

    def curvature(self, u: ArrayLike) -> np.ndarray:
        return np.zeros(len(_as_u(u)))

    # closed forms: a path of many short lines is built without array evaluations
    @property
    def start(self) -> np.ndarray:
        return self.p0.copy()

    @property
    def end(self) -> np.ndarray:
        return self.p1.copy()

    def start_tangent(self) -> np.ndarray:
        return self.direction.copy()

    def end_tangent(self) -> np.ndarray:
        return self.direction.copy()


class Arc(Curve):
    """Circular or helical arc about ``normal``, parametrized by arc length u ∈ [0, L].

    ``turns`` is LinuxCNC's signed rotation count: +1 counter-clockwise about ``normal`` (sweep in
    (0, 2π]), -1 clockwise, ±(1 + n) adds n full turns. The helix rises linearly along ``normal``.
    Where the end point's radius differs from the start's (G-code allows a small mismatch), the
    radius changes linearly with the angle (a spiral, as LinuxCNC does), so the arc ends exactly
    at the programmed end; u is then the angle scaled to [0, L0] and arc lengths come from the
    quadrature of the base class.
    """

    def __init__(
        self,
        start: Sequence[float],
        end: Sequence[float],
        center: Sequence[float],
        normal: Sequence[float] = (0.0, 0.0, 1.0),
        turns: int = 1,
    ) -> None:
        p0 = _vec(start, "start")
        p1 = _vec(end, "end")
        c = _vec(center, "center")
        nrm = _vec(normal, "normal")
        nn = float(np.linalg.norm(nrm))
        if nn == 0 or turns == 0:
            raise GeometryError("arc needs a non-zero normal and turns")
        nrm = nrm / nn
        r0 = p0 - c
        r0 = r0 - nrm * np.dot(r0, nrm)
        radius = float(np.linalg.norm(r0))
        if radius <= 0:
            raise GeometryError("arc radius is zero")
        e1 = r0 / radius
        e2 = np.cross(nrm, e1)
        r1 = p1 - c
        h = float(np.dot(p1 - p0, nrm))
        r1 = r1 - nrm * np.dot(r1, nrm)
        ang = math.atan2(float(np.dot(r1, e2)), float(np.dot(r1, e1)))  # (-π, π]
        ccw = ang % (2 * math.pi)
        if ccw <= 1e-12:
            ccw = 2 * math.pi
        if turns > 0:
            sweep = ccw + 2 * math.pi * (turns - 1)
        else:
            cw = 2 * math.pi - ccw if ccw < 2 * math.pi else 2 * math.pi
            if cw <= 1e-12:
                cw = 2 * math.pi
            sweep = -(cw + 2 * math.pi * (-turns - 1))
        r_end = float(np.linalg.norm(r1))
        self.center = c
        self.normal = nrm
        self.radius = radius
        self.end_radius = r_end if abs(r_end - radius) > 1e-12 * max(1.0, radius) else radius
        self.spiral = self.end_radius != radius
        self.e1, self.e2 = e1, e2
        self.sweep = sweep  # [rad], signed
        self.height = h
        self.turns = turns
        r_mean = 0.5 * (radius + self.end_radius)
        self._len = math.hypot(r_mean * sweep, h)  # parameter span (the length unless a spiral)
        if not self.spiral:
            self.__dict__["_length"] = self._len
        self._base = c + 0.0  # center in the start plane
        self._p_end = p1

    @property
    def interval(self) -> tuple[float, float]:
        return (0.0, self._len)

    def derivatives(self, u: ArrayLike, n: int = 3) -> list[np.ndarray]:
        uu = _as_u(u)
        w = self.sweep / self._len  # dθ/du
        th = uu * w
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        e1, e2, nrm = self.e1[None, :], self.e2[None, :], self.normal[None, :]
        rh = self.height / self._len  # dz/du along normal
        dr = (self.end_radius - self.radius) / self._len  # dR/du (0 unless a spiral)
        R = (self.radius + dr * uu)[:, None]
        E = c * e1 + s * e2  # radial unit vector, dE/dθ = F
        F = -s * e1 + c * e2
        out = [self._base[None, :] + R * E + (uu * rh)[:, None] * nrm]
        if n >= 1:
            out.append(dr * E + R * w * F + rh * nrm)
        if n >= 2:
            out.append(2 * dr * w * F - R * w**2 * E)
        if n >= 3:
            out.append(-3 * dr * w**2 * E - R * w**3 * F)
        return out

    def arc_length_between(self, ua: ArrayLike, ub: ArrayLike) -> np.ndarray:
        if self.spiral:
            return super().arc_length_between(ua, ub)
        return _as_u(ub) - _as_u(ua)

    def u_at_length(self, s: ArrayLike) -> np.ndarray:
        if self.spiral:
            return super().u_at_length(s)
        return clamp(_as_u(s), 0.0, self._len)

    def curvature(self, u: ArrayLike) -> np.ndarray:
        if self.spiral:
            return super().curvature(u)
        # helix: κ = R θ'^2 (with unit-speed parameter)
        w = self.sweep / self._len
        return np.full(len(_as_u(u)), self.radius * w * w)


class Nurbs(Curve):
    """NURBS of any degree on homogeneous coordinates (batched de Boor: ``geometry.deboor``).

    Knots may be any non-decreasing reals; they are normalized to [0, 1]. The curve must be clamped
    (first and last degree+1 knots equal), inner knot multiplicity ≤ degree, weights > 0.
    """

    def __init__(
        self,
        degree: int,
        knots: Sequence[float],
        points: Sequence[Sequence[float]] | np.ndarray,
        weights: Sequence[float] | None = None,
    ) -> None:
        p = int(degree)
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise GeometryError("NURBS control points must be an (n, 3) array")
        n = len(pts)
        w = np.ones(n) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
        kv = np.asarray(knots, dtype=float).reshape(-1)
        if p < 1:
            raise GeometryError(f"NURBS degree must be at least 1, got {p}")
        if n < p + 1:
            raise GeometryError(f"NURBS of degree {p} needs at least {p + 1} control points")
        if len(w) != n:
            raise GeometryError("one weight per control point is required")
        if len(kv) != n + p + 1:
            raise GeometryError(
                f"NURBS needs {n + p + 1} knots (control points + order), got {len(kv)}"
            )
        if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(w)) and np.all(np.isfinite(kv))):
            raise GeometryError("NURBS data must be finite")
        if np.any(w <= 0):
            raise GeometryError("NURBS weights must be positive")
        if np.any(np.diff(kv) < 0):
            raise GeometryError("NURBS knots must be non-decreasing")
        if kv[-1] <= kv[0]:
            raise GeometryError("NURBS knot vector spans no interval")
        kv = (kv - kv[0]) / (kv[-1] - kv[0])
        if np.any(kv[: p + 1] != 0.0) or np.any(kv[-(p + 1) :] != 1.0):
            raise GeometryError(f"NURBS must be clamped: first and last {p + 1} knots equal")
        inner = kv[p + 1 : -(p + 1)]
        if len(inner):
            _, counts = np.unique(inner, return_counts=True)
            if np.any(counts > p):
                raise GeometryError(f"inner knot multiplicity above the degree {p}")
        self.degree = p
        self.knots = kv
        self.points = pts
        self.weights = w
        hom = np.hstack([pts * w[:, None], w[:, None]])
        self._hom = np.ascontiguousarray(hom)
        self._breaks = np.unique(inner)

    @property
    def interval(self) -> tuple[float, float]:
        return (0.0, 1.0)

    def breakpoints(self) -> np.ndarray:
        return self._breaks

    def derivatives(self, u: ArrayLike, n: int = 3) -> list[np.ndarray]:
        uu = clamp(_as_u(u), 0.0, 1.0)
        # value and derivatives in one batched de Boor pass (scipy's BSpline without numba)
        return list(nurbs_derivatives(self.knots, self._hom, self.degree, uu, n))

    def speed(self, u: ArrayLike) -> np.ndarray:
        """‖C′(u)‖ in one compiled pass (bit-identical to the norm of the first derivative)."""
        return nurbs_speed(self.knots, self._hom, self.degree, clamp(_as_u(u), 0.0, 1.0))
