"""Contour error: distance from each actual position to the commanded path.

The commanded path is the polyline through the setpoints (1 kHz setpoints lie within the
chord tolerance of the programmed curve, so the polyline is that curve to within δ).
`polyline_distances` is exact (the global minimum over every segment) and vectorized:

1. an upper bound per point: the nearest vertex, or a segment near the same period (the
   actual position trails its setpoint by about one period);
2. every segment that could be closer has an endpoint within bound + longest segment of the
   point: a KD-tree over the (de-duplicated) vertices finds them, and the minimum over those
   candidates is the exact distance.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree


def segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[mm] distance of points ``p`` (..., d) to the segments ``a``–``b`` (..., d, broadcast).

    A degenerate segment (a = b) is a point. The one point-to-segment distance of the package:
    contour error here, chord error in :mod:`cnc_emu.telemetry.metrics`.
    """
    ab = b - a
    ap = p - a
    den = np.einsum("...i,...i->...", ab, ab)
    num = np.einsum("...i,...i->...", ap, ab)
    num, den = np.broadcast_arrays(num, den)
    t = np.divide(num, den, out=np.zeros(num.shape), where=den > 0.0)
    np.clip(t, 0.0, 1.0, out=t)
    d = ap - t[..., None] * ab
    return np.sqrt(np.einsum("...i,...i->...", d, d))


def _window_bound(poly: np.ndarray, pts: np.ndarray, reach: int) -> np.ndarray:
    n = len(pts)
    m = len(poly) - 1
    out = np.full(n, np.inf)
    base = np.minimum(np.arange(n), m - 1) if m > 0 else np.zeros(n, dtype=int)
    for off in range(-reach, reach + 1):
        idx = base + off
        ok = (idx >= 0) & (idx < m)
        if not ok.any():
            continue
        ii = idx[ok]
        d = segment_distances(pts[ok], poly[ii], poly[ii + 1])
        out[ok] = np.minimum(out[ok], d)
    return out


def polyline_distances(
    poly: np.ndarray, pts: np.ndarray, reach: int = 3, chunk: int = 4096
) -> np.ndarray:
    """[mm] exact distance from every point of `pts` (n, d) to the polyline `poly` (m, d)."""
    poly = np.asarray(poly, dtype=float)
    pts = np.asarray(pts, dtype=float)
    if len(pts) == 0:
        return np.zeros(0)
    if len(poly) == 0:
        return np.full(len(pts), np.inf)
    if len(poly) == 1:
        return np.linalg.norm(pts - poly[0], axis=1)
    keep = np.ones(len(poly), dtype=bool)
    keep[1:] = np.any(poly[1:] != poly[:-1], axis=1)
    verts = poly[keep]
    if len(verts) == 1:
        return np.linalg.norm(pts - verts[0], axis=1)
    tree = cKDTree(verts)
    nearest, _ = tree.query(pts, k=1)
    bound = np.minimum(_window_bound(poly, pts, reach), nearest)
    seg_len = float(np.linalg.norm(np.diff(verts, axis=0), axis=1).max())
    out = bound.copy()
    for lo in range(0, len(pts), chunk):
        hi = min(lo + chunk, len(pts))
        _refine(tree, verts, pts[lo:hi], bound[lo:hi] + seg_len * (1.0 + 1e-12) + 1e-12, out[lo:hi])
    return out


def _refine(
    tree: cKDTree, verts: np.ndarray, pts: np.ndarray, radius: np.ndarray, out: np.ndarray
) -> None:
    hits = tree.query_ball_point(pts, radius)
    counts = np.fromiter((len(h) for h in hits), dtype=np.intp, count=len(hits))
    if counts.sum() == 0:
        return
    owner = np.repeat(np.arange(len(pts)), counts)
    vert = np.concatenate([np.asarray(h, dtype=np.intp) for h in hits if len(h)])
    m = len(verts) - 1
    seg = np.concatenate([vert - 1, vert])  # each vertex v touches segments v-1 and v
    own = np.concatenate([owner, owner])
    ok = (seg >= 0) & (seg < m)
    seg, own = seg[ok], own[ok]
    d = segment_distances(pts[own], verts[seg], verts[seg + 1])
    np.minimum.at(out, own, d)


def contour_errors(path: Any, setpoints: Any, actual: np.ndarray) -> np.ndarray:
    """[mm] distance of each actual position (n, 3) to the polyline of the setpoints.

    `setpoints` is an (m, 3) array or an object with an ``xyz`` (m, 3) attribute (the
    interpolator's Setpoints); `path` is accepted for the controller's call signature and not
    needed (the setpoints are within the chord tolerance of it).
    """
    poly = getattr(setpoints, "xyz", setpoints)
    return polyline_distances(np.asarray(poly, dtype=float), np.asarray(actual, dtype=float))
