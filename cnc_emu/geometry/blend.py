"""Curvature-continuous corner blends: a quintic Bézier that joins two curves with G2 continuity.

The blend from point P_a (on the incoming curve, trimmed there) to P_b (on the outgoing curve) is
the quintic with the Hermite data

    B(0) = P_a,  B'(0) = λ·T_a,  B''(0) = λ²·K_a,
    B(1) = P_b,  B'(1) = λ·T_b,  B''(1) = λ²·K_b,

where T is the unit tangent and K = κN the curvature vector of the neighbour at the trim point, so
position, tangent direction and curvature vector are continuous at both ends (G2). On lines K = 0
and the first and last three control points lie on the lines. λ sets how far the inner control
points reach toward the corner; it is taken from the corner's turn angle (``blend_lambda``), a fit
that minimizes the time to traverse a line–line blend of given deviation under axis acceleration
and jerk limits (measured for turns of 5°–170°).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cnc_emu.errors import GeometryError
from cnc_emu.geometry.curves import ArrayLike, Curve, _as_u


class BezierCurve(Curve):
    """Polynomial Bézier curve of any degree on u ∈ [0, 1] (power basis, Horner evaluation)."""

    def __init__(self, control_points: Sequence[Sequence[float]] | np.ndarray) -> None:
        pts = np.asarray(control_points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise GeometryError("a Bézier curve needs at least two 3-D control points")
        if not np.all(np.isfinite(pts)):
            raise GeometryError("Bézier control points must be finite")
        self.points = pts
        n = len(pts) - 1
        self.degree = n
        # power-basis coefficients: C(u) = Σ a_k u^k with a_k = C(n,k) Σ_i (-1)^(k-i) C(k,i) P_i
        coef = np.zeros_like(pts)
        for k in range(n + 1):
            acc = np.zeros(3)
            for i in range(k + 1):
                acc += (-1) ** (k - i) * math.comb(k, i) * pts[i]
            coef[k] = math.comb(n, k) * acc
        self._coef = [coef]
        for _ in range(3):
            c = self._coef[-1]
            m = len(c)
            self._coef.append(c[1:] * np.arange(1, m)[:, None] if m > 1 else np.zeros((1, 3)))

    @property
    def interval(self) -> tuple[float, float]:
        return (0.0, 1.0)

    def derivatives(self, u: ArrayLike, n: int = 3) -> list[np.ndarray]:
        uu = np.clip(_as_u(u), 0.0, 1.0)[:, None]
        out = []
        for k in range(n + 1):
            c = self._coef[k] if k < len(self._coef) else np.zeros((1, 3))
            acc = np.broadcast_to(c[-1], (len(uu), 3)).copy()
            for row in c[-2::-1]:
                acc = acc * uu + row
            out.append(acc)
        return out

    @property
    def start(self) -> np.ndarray:
        return self.points[0].copy()

    @property
    def end(self) -> np.ndarray:
        return self.points[-1].copy()


# λ/d against the turn angle (d: mean trim distance), from the line–line fit described above
_LAMBDA_TURN = np.radians([0.0, 45.0, 90.0, 135.0, 180.0])
_LAMBDA_RATIO = np.array([2.0, 2.0, 1.75, 1.25, 1.0])


def blend_lambda(turn: float, d_mean: float) -> float:
    """λ for a corner of tangent turn ``turn`` [rad] trimmed by ``d_mean`` [mm] on each side."""
    return float(np.interp(turn, _LAMBDA_TURN, _LAMBDA_RATIO)) * d_mean


def g2_blend(
    pa: np.ndarray,
    ta: np.ndarray,
    ka: np.ndarray,
    pb: np.ndarray,
    tb: np.ndarray,
    kb: np.ndarray,
    lam: float,
) -> BezierCurve:
    """The quintic G2 Hermite blend of the module docstring."""
    p1 = pa + lam / 5.0 * ta
    p2 = 2.0 * p1 - pa + lam * lam / 20.0 * ka
    p4 = pb - lam / 5.0 * tb
    p3 = 2.0 * p4 - pb + lam * lam / 20.0 * kb
    return BezierCurve(np.array([pa, p1, p2, p3, p4, pb]))
