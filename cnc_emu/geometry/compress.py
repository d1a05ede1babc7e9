"""Runs of G1 moves made smooth: LinuxCNC's collinear merge, and a C² spline compressor.

Both return *items* ``(first, last, curve, used)``: original segments ``first..last`` (inclusive)
become ``curve``, which stays within ``used`` [mm] of their polyline (0 for an untouched move).

- ``merge_collinear``: greedy, as LinuxCNC's naive CAM detector: a run of lines whose inner points
  lie within Q of the line joining its ends becomes that line. Q is half the G64 tolerance here, so
  the corner blend after it has the other half.
- ``compress_runs``: a run of short lines with gentle turns (``MAX_RUN_TURN``, ``MAX_RUN_MOVE``)
  becomes one clamped cubic B-spline (C², so curvature-continuous) that starts and ends at the
  run's end points. It is a penalized least-squares fit (P-spline: second differences of the
  control points) on chord-length parameters; knots are added where the spline leaves the
  tolerance, and the deviation is measured from dense samples of the spline to the polyline.
  A run that cannot be fitted stays as its lines.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.linalg import solveh_banded
from scipy.ndimage import gaussian_filter1d

from cnc_emu.geometry.curves import Curve, Line, Nurbs

FIT_SHARE = 0.5  # share of the G64 tolerance a collinear merge may use
FIT_SHARE_SPLINE = 0.85  # share a fitted spline may use (blends measure what is left locally)
MAX_RUN_TURN = math.radians(60.0)  # [rad] a sharper turn ends a run (it becomes a blended corner)
MAX_RUN_MOVE = 5.0  # [mm] a longer line ends a run (it stays a line)
MIN_RUN_MOVES = 3  # fewer moves are not fitted
MAX_RUN_POINTS = 4000  # longer runs are fitted in pieces
POINTS_PER_KNOT = 3.0  # initial knot spacing, in data points
FIT_ROUNDS = 40
SAMPLES_PER_MOVE = 6  # spline samples per data interval for the deviation check
START_WEIGHT = 1e8  # initial second-difference penalty (nearly a straight line)
PENALTY_STENCIL = (-1.0, 3.0, -3.0, 1.0)  # third differences of the control points (jerk)
WEIGHT_STEP = 0.3  # penalty factor per round where the fit leaves the tolerance
KERNEL_WIDTH = 6.0  # [knot spans] the penalty is lowered in a Gaussian window this wide
END_ZONE_TOL = 10.0  # [tolerances] the stretch at each end held to END_SHARE of the tolerance
END_SHARE = 0.35
MOVES_PER_SPAN = 1.0  # data moves per (uniform) knot span
MERGE_MAX = 200  # moves merged into one line at most

Item = tuple[int, int, Curve, float]


class FittedSpline(Nurbs):
    """A cubic B-spline fitted to a run of G1 moves (a NURBS with unit weights)."""

    fitted = True

    def __init__(
        self,
        knots: np.ndarray,
        points: np.ndarray,
        moves: int,
        deviation: float,
        dev_u: np.ndarray,
        dev: np.ndarray,
    ) -> None:
        super().__init__(3, knots, points)
        self.moves = moves
        self.deviation = deviation
        self._dev_u, self._dev = dev_u, dev

    def deviation_between(self, u0: float, u1: float) -> float:
        """Largest measured distance to the polyline for parameters in [u0, u1] (and next to it)."""
        k0 = max(0, int(np.searchsorted(self._dev_u, u0)) - 1)
        k1 = min(len(self._dev), int(np.searchsorted(self._dev_u, u1, side="right")) + 1)
        return float(np.max(self._dev[k0:k1])) if k1 > k0 else self.deviation


def _runs(segments: list, breaks: set[int], tol_of: Callable, max_move: float) -> list:
    """Maximal runs [i0, i1] of feed lines in G64 with one feed and tolerance, and gentle turns."""
    runs = []
    i = 0
    n = len(segments)

    def ok(seg) -> bool:
        return (
            isinstance(seg.curve, Line)
            and seg.kind.value == "feed"
            and seg.path_mode.value == "G64"
            and seg.curve.length <= max_move
        )

    while i < n:
        if not ok(segments[i]):
            i += 1
            continue
        j = i
        while j + 1 < n and j not in breaks and ok(segments[j + 1]):
            a, b = segments[j], segments[j + 1]
            if a.feed != b.feed or tol_of(a) != tol_of(b):
                break
            if float(np.dot(a.curve.direction, b.curve.direction)) < math.cos(MAX_RUN_TURN):
                break
            j += 1
        runs.append((i, j))
        i = j + 1
    return runs


def _singles(i0: int, i1: int, segments: list) -> list[Item]:
    return [(i, i, segments[i].curve, 0.0) for i in range(i0, i1 + 1)]


def _points(segments: list, i0: int, i1: int) -> np.ndarray:
    return np.vstack([segments[i0].curve.p0] + [segments[i].curve.p1 for i in range(i0, i1 + 1)])


def merge_collinear(segments: list, breaks: set[int], tol_of: Callable) -> list[Item]:
    """LinuxCNC's naive CAM merge within half the tolerance (module docstring)."""
    items: list[Item] = []
    last = -1
    for i0, i1 in _runs(segments, breaks, tol_of, math.inf):
        items.extend(_singles(last + 1, i0 - 1, segments))
        last = i1
        pts = _points(segments, i0, i1)
        q = FIT_SHARE * tol_of(segments[i0])
        a = 0
        while a <= i1 - i0:
            b = a + 1  # points a..b: moves a..b-1 of the run
            used = 0.0
            while b + 1 <= i1 - i0 + 1 and b - a < MERGE_MAX:
                dev = _dist_to_chord(pts[a + 1 : b + 1], pts[a], pts[b + 1])
                if dev > q:
                    break
                used = max(used, dev)
                b += 1
            if b - a == 1:
                items.append((i0 + a, i0 + a, segments[i0 + a].curve, 0.0))
            else:
                items.append((i0 + a, i0 + b - 1, Line(pts[a], pts[b]), used))
            a = b
    items.extend(_singles(last + 1, len(segments) - 1, segments))
    return items


def _dist_to_chord(x: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    d = q - p
    L2 = float(d @ d)
    if L2 <= 0:
        return math.inf
    t = np.clip((x - p) @ d / L2, 0.0, 1.0)
    if np.any(((x - p) @ d) < -1e-12) or np.any(((x - p) @ d) > L2 + 1e-12):
        return math.inf  # a point behind an end: not a run along one line
    r = x - p - t[:, None] * d
    return float(np.sqrt(np.max(np.sum(r * r, axis=1))))


def compress_runs(segments: list, breaks: set[int], tol_of: Callable) -> list[Item]:
    """Fit each run of short lines by a cubic spline within half the tolerance."""
    items: list[Item] = []
    last = -1
    for i0, i1 in _runs(segments, breaks, tol_of, MAX_RUN_MOVE):
        items.extend(_singles(last + 1, i0 - 1, segments))
        last = i1
        start = i0
        while start <= i1:
            stop = min(i1, start + MAX_RUN_POINTS - 1)
            if stop - start + 1 < MIN_RUN_MOVES:
                items.extend(_singles(start, stop, segments))
            else:
                tol = FIT_SHARE_SPLINE * tol_of(segments[start])
                fit = fit_polyline(_points(segments, start, stop), tol)
                if fit is None:
                    items.extend(_singles(start, stop, segments))
                else:
                    items.append((start, stop, fit, fit.deviation))
            start = stop + 1
    items.extend(_singles(last + 1, len(segments) - 1, segments))
    return items


def _knot_vector(inner: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0] * 4, inner, [1.0] * 4))


def _banded(A: sp.spmatrix, nb: int) -> np.ndarray:
    """Upper banded storage of a symmetric sparse matrix for ``solveh_banded``."""
    n = A.shape[0]
    ab = np.zeros((nb + 1, n))
    for k in range(nb + 1):
        ab[nb - k, k:] = A.diagonal(k)
    return ab


class _Fitter:
    """Penalized least squares of a clamped cubic with fixed ends, for changing local weights."""

    def __init__(self, t: np.ndarray, pts: np.ndarray, kv: np.ndarray) -> None:
        nc = len(kv) - 4
        B = BSpline.design_matrix(t, kv, 3).tocsc()
        self.nc, self.pts = nc, pts
        self.rhs = pts - B[:, [0]] @ pts[[0]] - B[:, [nc - 1]] @ pts[[-1]]
        self.Bi = B[:, 1 : nc - 1]
        self.BtB = (self.Bi.T @ self.Bi).tocsc()
        self.Btr = self.Bi.T @ self.rhs
        D = sp.diags(
            PENALTY_STENCIL, range(len(PENALTY_STENCIL)), shape=(nc - len(PENALTY_STENCIL) + 1, nc)
        ).tocsc()
        self.Di = D[:, 1 : nc - 1]
        self.drhs = -(D[:, [0]] @ pts[[0]] + D[:, [nc - 1]] @ pts[[-1]])

    def solve(self, w: np.ndarray) -> np.ndarray:
        W = sp.diags(w)
        A = (self.BtB + self.Di.T @ W @ self.Di).tocsc()
        b = self.Btr + self.Di.T @ (w[:, None] * self.drhs)
        inner = solveh_banded(_banded(A, 3), b, check_finite=False)
        return np.vstack([self.pts[0], inner, self.pts[-1]])


def _deviation(spl: BSpline, t: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spline-to-polyline distance at dense samples, and the samples' parameters."""
    n = len(t) - 1
    f = np.arange(SAMPLES_PER_MOVE) / SAMPLES_PER_MOVE
    ts = np.concatenate([(t[:-1, None] + f[None, :] * np.diff(t)[:, None]).ravel(), t[-1:]])
    seg = np.minimum(np.repeat(np.arange(n), SAMPLES_PER_MOVE), n - 1)
    seg = np.concatenate([seg, [n - 1]])
    x = spl(ts)
    best = np.full(len(ts), np.inf)
    for off in range(-4, 5):
        k = np.clip(seg + off, 0, n - 1)
        a, b = pts[k], pts[k + 1]
        ab = b - a
        den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
        u = np.clip(np.sum((x - a) * ab, axis=1) / den, 0.0, 1.0)
        r = x - a - u[:, None] * ab
        best = np.minimum(best, np.sqrt(np.sum(r * r, axis=1)))
    return best, ts


def fit_polyline(pts: np.ndarray, tol: float) -> FittedSpline | None:
    """A clamped cubic B-spline through the ends of ``pts`` within ``tol`` of the polyline.

    Knots at the data points (a smoothing spline); the second-difference penalty starts high
    (nearly straight) and is lowered locally, by ``WEIGHT_STEP``, wherever the spline leaves the
    tolerance, so the fit is as smooth as the tolerance allows.
    """
    chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = float(np.sum(chord))
    n = len(pts) - 1
    if n < MIN_RUN_MOVES or total <= 0 or tol <= 0 or np.any(chord <= 0):
        return None
    t = np.concatenate(([0.0], np.cumsum(chord))) / total
    t[-1] = 1.0
    spans = max(4, int(math.ceil(n / MOVES_PER_SPAN)))
    kv = _knot_vector(np.linspace(0.0, 1.0, spans + 1)[1:-1])  # uniform: the penalty is ∫|C‴|²
    fitter = _Fitter(t, pts, kv)
    nw = fitter.nc - len(PENALTY_STENCIL) + 1
    # penalty row r couples coefficients r..r+2, whose support centres sit near t at index r
    w = np.full(nw, START_WEIGHT)
    allowed = None
    for _ in range(FIT_ROUNDS):
        try:
            ctrl = fitter.solve(w)
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(ctrl)):
            return None
        spl = BSpline(kv, ctrl, 3)
        dev, ts = _deviation(spl, t, pts)
        if allowed is None:
            # near the ends less: the corner blends there need the rest of the tolerance
            from_end = np.minimum(ts, 1.0 - ts) * total
            allowed = np.where(from_end < END_ZONE_TOL * tol, END_SHARE * tol, tol)
        worst = float(np.max(dev))
        if np.all(dev <= allowed):
            try:
                return FittedSpline(kv, ctrl, n, worst, ts, dev)
            except Exception:  # noqa: BLE001 - a degenerate fit stays as lines
                return None
        # lower the penalty smoothly around the rows where the fit leaves the tolerance
        viol = np.zeros(nw)
        bad_i = np.floor(ts[dev > 0.98 * allowed] * spans).astype(int)
        np.add.at(viol, np.clip(bad_i, 0, nw - 1), 1.0)
        spread = gaussian_filter1d(np.minimum(viol, 1.0), KERNEL_WIDTH, mode="constant")
        spread *= math.sqrt(2.0 * math.pi) * KERNEL_WIDTH  # an isolated row counts fully
        w = w * np.exp(math.log(WEIGHT_STEP) * np.minimum(spread, 1.0))
    return None
