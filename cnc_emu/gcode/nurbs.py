"""NURBS helpers for the interpreter: validation, knot normalization, exact sampling.

Two dialects feed one canonical NurbsMove (degree = order - 1, knots normalized to [0, 1]):
Fanuc-style ``G6.2`` gives explicit knots; LinuxCNC's ``G5.2 ... G5.3`` gives control points only
and uses LinuxCNC's clamped uniform knot vector (``nurbs_G5_knot_vector_creator``): for n + 1
control points and order k the knots are k zeros, then 1 .. n - k + 1, then k copies of n - k + 2.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline

KNOT_EPS = 1e-12


class NurbsSpecError(Exception):
    """A NURBS definition is invalid; ``index`` is the offending knot or point (or -1)."""

    def __init__(self, message: str, index: int = -1) -> None:
        super().__init__(message)
        self.message = message
        self.index = index


def linuxcnc_knots(n_points: int, order: int) -> list[float]:
    """LinuxCNC's G5.2 knot vector for ``n_points`` control points, normalized to [0, 1]."""
    n = n_points - 1
    k = order
    top = float(n - k + 2)
    knots = []
    for i in range(n + k + 1):
        if i < k:
            knots.append(0.0)
        elif i <= n:
            knots.append((i - k + 1) / top)
        else:
            knots.append(1.0)
    return knots


def validate_knots(knots: list[float], n_points: int, order: int, prefix: str = "G6.2") -> None:
    """Check a Fanuc knot vector; raise NurbsSpecError naming the offending knot index."""
    degree = order - 1
    if n_points < order:
        raise NurbsSpecError(
            f"{prefix} NURBS needs at least {order} control points for order {order}, "
            f"got {n_points}"
        )
    if len(knots) != n_points + order:
        raise NurbsSpecError(
            f"{prefix} NURBS knot count {len(knots)} must equal control points ({n_points}) "
            f"+ order ({order}) = {n_points + order}"
        )
    for i in range(1, len(knots)):
        if knots[i] < knots[i - 1]:
            raise NurbsSpecError(f"{prefix} NURBS knots must be non-decreasing", i)
    if knots[-1] - knots[0] <= KNOT_EPS * max(1.0, abs(knots[0])):
        raise NurbsSpecError(f"{prefix} NURBS knot vector has zero span", len(knots) - 1)
    for i in range(1, order):
        if knots[i] != knots[0]:
            raise NurbsSpecError(f"{prefix} NURBS first {order} knots must be equal", i)
        j = len(knots) - 1 - i
        if knots[j] != knots[-1]:
            raise NurbsSpecError(f"{prefix} NURBS last {order} knots must be equal", j)
    run = 1
    for i in range(order, n_points):
        v = knots[i]
        if v == knots[0] or v == knots[-1]:
            raise NurbsSpecError(f"{prefix} NURBS end knot multiplicity exceeds order {order}", i)
        run = run + 1 if v == knots[i - 1] else 1
        if run > degree:
            raise NurbsSpecError(
                f"{prefix} NURBS inner knot multiplicity {run} exceeds degree {degree}", i
            )


def normalize_knots(knots: list[float]) -> tuple[float, ...]:
    """Map a knot vector affinely onto [0, 1] (ends exact)."""
    k0, k1 = knots[0], knots[-1]
    span = k1 - k0
    out = [(k - k0) / span for k in knots]
    n_end = sum(1 for k in knots if k == k0)
    for i in range(n_end):
        out[i] = 0.0
    for i in range(len(out) - sum(1 for k in knots if k == k1), len(out)):
        out[i] = 1.0
    return tuple(out)


def sample_nurbs(
    degree: int,
    knots: tuple[float, ...],
    points: np.ndarray,
    weights: np.ndarray,
    per_span: int = 64,
) -> np.ndarray:
    """Exact points of the rational curve at ``per_span`` samples per non-empty knot span."""
    kv = np.asarray(knots, dtype=float)
    pw = np.asarray(points, dtype=float) * np.asarray(weights, dtype=float)[:, None]
    hom = np.hstack([pw, np.asarray(weights, dtype=float)[:, None]])
    spline = BSpline(kv, hom, degree, extrapolate=False)
    spans = np.unique(kv[degree : len(kv) - degree])
    u = np.concatenate(
        [np.linspace(a, b, per_span, endpoint=False) for a, b in zip(spans[:-1], spans[1:])]
        + [np.array([spans[-1] - 1e-15 * max(1.0, abs(spans[-1]))])]
    )
    h = spline(u)
    return h[:, :3] / h[:, 3:4]


def polyline_length(pts: np.ndarray) -> float:
    """Length of the polyline through ``pts`` (rows)."""
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
