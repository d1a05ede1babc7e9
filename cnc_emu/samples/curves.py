"""Test and benchmark curves of the planners beside the star (`cnc_emu.samples.star`).

`pentagram_nurbs`: a cubic NURBS whose control points are a pentagram's ten vertices (tips at
r = 50 mm with weight 4, inner vertices at r = 20 mm with weight 1), clamped at the top tip,
closed: five sharp curvature peaks (κ ≈ 2 /mm) and five milder ones, sharper than the star.
The MTTP benchmark against toppra and the planner tests whose figures were measured on it use it.

`rose_curve` and `heart_curve`: cubic interpolating splines through a rose and a heart, for the
jerk-bounded optimum benchmark (`cnc_emu.bench.optimum`).
"""

from __future__ import annotations

import numpy as np

from cnc_emu.geometry import Nurbs, Path, PathSegment, SegmentKind


def pentagram_control_points() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (11, 3), weights (11,), knots (15,)) of the pentagram curve."""
    k = np.arange(11)
    th = np.pi / 2 + k * np.pi / 5
    r = np.where(k % 2 == 0, 50.0, 20.0)
    pts = np.column_stack([r * np.cos(th), r * np.sin(th), np.zeros(11)])
    pts[-1] = pts[0]
    w = np.where(k % 2 == 0, 4.0, 1.0)
    p = 3
    knots = np.concatenate([np.zeros(p + 1), np.linspace(0, 1, 11 - p + 1)[1:-1], np.ones(p + 1)])
    return pts, w, knots


def pentagram_nurbs() -> Nurbs:
    """The pentagram curve as a Nurbs."""
    pts, w, knots = pentagram_control_points()
    return Nurbs(3, knots, pts, w)


def pentagram_path(feed: float = 500.0) -> Path:
    """The pentagram curve as a one-segment Path at ``feed`` mm/s."""
    return Path.from_segments([PathSegment(pentagram_nurbs(), SegmentKind.FEED, feed, 1)])


def _through(points: np.ndarray) -> Nurbs:
    """The cubic interpolating B-spline through ``points`` (chord-length parameter), as a Nurbs."""
    from scipy.interpolate import make_interp_spline

    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    sp = make_interp_spline(t / t[-1], points, k=3)
    return Nurbs(3, np.asarray(sp.t), np.asarray(sp.c), np.ones(len(sp.c)))


def rose_curve(petals: int = 3, radius: float = 30.0, points: int = 240) -> Nurbs:
    """A rose r = R cos(kθ), θ ∈ [0, π] (k odd: k petals), through ``points`` points, in XY."""
    th = np.linspace(0.0, np.pi, points)
    r = radius * np.cos(petals * th)
    return _through(np.column_stack([r * np.cos(th), r * np.sin(th), np.zeros(points)]))


def heart_curve(scale: float = 2.0, points: int = 300) -> Nurbs:
    """The heart curve (16 sin³t, 13 cos t − 5 cos 2t − 2 cos 3t − cos 4t) · scale, in XY: a
    cusp-like dip at the top and a sharp tip at the bottom."""
    t = np.linspace(0.0, 2 * np.pi, points)
    x = 16 * np.sin(t) ** 3
    y = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    return _through(scale * np.column_stack([x, y, np.zeros(points)]))


def trochoid(a: float, b: float, k: int, points: int = 400) -> Nurbs:
    """The closed curve (a cos t + b cos kt, a sin t − b sin kt), t ∈ [0, 2π], in XY, through
    ``points`` points: k + 1 waves per turn, without loops where b·k < a."""
    t = np.linspace(0.0, 2.0 * np.pi, points)
    x = a * np.cos(t) + b * np.cos(k * t)
    y = a * np.sin(t) - b * np.sin(k * t)
    return _through(np.column_stack([x, y, np.zeros(points)]))
