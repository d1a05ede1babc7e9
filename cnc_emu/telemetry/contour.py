"""Contour error: distance from each actual position to the exact programmed path.

`contour_errors` measures against the path's own curves (lines, arcs, NURBS), not against
the polyline of the setpoints: every actual point is first matched to the nearest point of a
dense polyline sampled *on* the curves, then that curve parameter is refined by Newton's
method on ``(C(u) - q)·C'(u) = 0`` (the foot of the perpendicular), and the distance is the
smaller of the refined and the starting point's distance (both are points of the curve, so the
result is never below the true distance, and it is above it by far less than the sampling
polyline's sagitta). The same code serves every planner: it only needs the Path.

`polyline_distances` (used for the dense polyline and for plain point sets) is exact (the
global minimum over every segment) and vectorized:

1. an upper bound per point: the nearest vertex, or a segment near the same period (the
   actual position trails its setpoint by about one period);
2. every segment that could be closer has an endpoint within bound + longest segment of the
   point: a KD-tree over the (de-duplicated) vertices finds them, and the minimum over those
   candidates is the exact distance.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from cnc_emu.geometry.curves import segment_distances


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


def _sample_path(
    path: Any, step: float, span: tuple[int, int] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (m, 3), segment index (m,), curve parameter (m,)) every ≤ `step` mm of arc,
    on the segments [a, b) of `span` (default: all)."""
    pts, seg, par = [], [], []
    a, b = span if span is not None else (0, len(path.segments))
    for i in range(a, b):
        c = path.segments[i].curve
        length = float(c.length)
        n = max(2, int(math.ceil(length / step)) + 1)
        u = c.u_at_length(np.linspace(0.0, length, n))
        brk = np.asarray(c.breakpoints(), dtype=float)
        if len(brk):  # knots: where a NURBS may turn fastest
            u = np.unique(np.concatenate((u, brk)))
        pts.append(c(u))
        seg.append(np.full(len(u), i))
        par.append(u)
    return np.concatenate(pts), np.concatenate(seg), np.concatenate(par)


def _nearest_vertex_pair(poly: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of the nearest polyline segment's start, fraction along it) for each point,
    among the segments that touch one of the point's nearest vertices."""
    tree = cKDTree(poly)
    kk = min(8, len(poly))  # several: coincident vertices (junctions, closed curves)
    _, jj = tree.query(pts, k=kk)
    jj = jj.reshape(len(pts), kk)
    m = len(poly) - 1
    best_i = np.minimum(jj[:, 0], m - 1)
    best_t = np.zeros(len(pts))
    best_d = np.full(len(pts), np.inf)
    for i in [c for col in jj.T for c in (col - 1, col)]:
        ok = (i >= 0) & (i < m)
        ii = np.where(ok, i, 0)
        a, b = poly[ii], poly[ii + 1]
        ab = b - a
        den = np.einsum("ij,ij->i", ab, ab)
        t = np.divide(
            np.einsum("ij,ij->i", pts - a, ab), den, out=np.zeros(len(pts)), where=den > 0
        )
        t = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(pts - a - t[:, None] * ab, axis=1)
        better = ok & (d < best_d)
        best_i = np.where(better, ii, best_i)
        best_t = np.where(better, t, best_t)
        best_d = np.where(better, d, best_d)
    return best_i, best_t


def path_distances(
    path: Any,
    pts: np.ndarray,
    step: float = 0.05,
    iters: int = 6,
    span: tuple[int, int] | None = None,
) -> np.ndarray:
    """[mm] distance from every point (n, 3) to the exact curves of `path` (a geometry Path),
    or to its segments [a, b) of `span`."""
    pts = np.asarray(pts, dtype=float)
    if len(pts) == 0:
        return np.zeros(0)
    poly, seg, par = _sample_path(path, step, span)
    if len(poly) < 2:
        return np.linalg.norm(pts - poly[:1], axis=1)
    i, t = _nearest_vertex_pair(poly, pts)
    # start on the curve of the nearer vertex of the matched polyline segment
    same = seg[i] == seg[i + 1]
    u0 = np.where(same, par[i] + t * (par[i + 1] - par[i]), np.where(t < 0.5, par[i], par[i + 1]))
    s0 = np.where(same | (t < 0.5), seg[i], seg[i + 1])
    out = np.empty(len(pts))
    for k in np.unique(s0):
        sel = np.flatnonzero(s0 == k)
        c = path.segments[int(k)].curve
        lo, hi = c.interval
        q = pts[sel]
        u = np.clip(u0[sel], lo, hi)
        d_start = np.linalg.norm(c(u) - q, axis=1)
        for _ in range(iters):
            p, d1, d2 = c.derivatives(u, 2)
            r = p - q
            f = np.einsum("ij,ij->i", r, d1)
            fp = np.einsum("ij,ij->i", d1, d1) + np.einsum("ij,ij->i", r, d2)
            step_u = np.divide(f, fp, out=np.zeros_like(f), where=fp > 0)
            u = np.clip(u - step_u, lo, hi)
        d_newton = np.linalg.norm(c(u) - q, axis=1)
        out[sel] = np.minimum(d_start, d_newton)
    return out


def contour_errors(path: Any, setpoints: Any, actual: np.ndarray) -> np.ndarray:
    """[mm] distance of each actual position (n, 3) to the exact programmed path.

    `path` is the run's geometry Path: the distance is to the segments the setpoints ran on
    (their ``segment`` column, one segment either side), so that a run stopped early costs its
    own part of the path, not the whole program's. Without a path (None) the distance is to the
    polyline of `setpoints` (an (m, 3) array or an object with an ``xyz`` (m, 3) attribute).
    """
    if path is not None and getattr(path, "segments", None):
        span = None
        ran = getattr(setpoints, "segment", None)
        if ran is not None and len(ran):
            n = len(path.segments)
            span = (max(0, int(np.min(ran)) - 1), min(n, int(np.max(ran)) + 2))
        return path_distances(path, np.asarray(actual, dtype=float), span=span)
    poly = getattr(setpoints, "xyz", setpoints)
    return polyline_distances(np.asarray(poly, dtype=float), np.asarray(actual, dtype=float))
