"""Runs of G1 moves made smooth: LinuxCNC's collinear merge, and a C⁴ spline compressor.

Both return *items* ``(first, last, curve, used)``: original segments ``first..last`` (inclusive)
become ``curve``, which stays within ``used`` [mm] of their polyline (0 for an untouched move).

- ``merge_collinear``: greedy, as LinuxCNC's naive CAM detector: a run of lines whose inner points
  lie within Q of the line joining its ends becomes that line. Q is half the G64 tolerance here, so
  the corner blend after it has the other half.
- ``compress_runs``: a run of short lines with gentle turns (``MAX_RUN_TURN``, ``MAX_RUN_MOVE``)
  becomes one clamped quintic B-spline (C⁴: curvature and its derivative continuous, so the v³
  jerk term of the planners is continuous too) that starts and ends at the run's end points.
  It is a penalized least-squares fit (P-spline: uniform knots, one span per move, or two where
  one per move does not fit, a penalty on the third differences of the control points, i.e. on
  ∫|C‴|²) on chord-length parameters. The
  penalty is the stiffest one (bisection in log scale) that keeps the spline within the
  tolerance, measured from samples of the spline to the polyline and verified finely where it
  comes close (0.95 of the G64 tolerance, all of it up to the end points: the corner blends at
  the run's ends are measured against the programmed moves, not against the spline). A run
  that cannot be fitted is split at its sharpest turn; what
  still cannot be fitted is merged as LinuxCNC's detector does, within ``LEFTOVER_SHARE`` of the
  tolerance (a 0.01 mm move between two long ones would otherwise hold both corner blends to
  5 µm trims).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.linalg import solveh_banded

from cnc_emu.geometry.curves import Curve, Line, Nurbs, segment_distances
from cnc_emu.geometry.deboor import (
    HAVE_NUMBA,
    design_normal_equations,
    penalty_system,
    polyline_distances,
)

FIT_SHARE = 0.5  # share of the G64 tolerance a collinear merge may use
FIT_SHARE_SPLINE = 0.95  # share a fitted spline may use (blends are measured against the program)
MAX_RUN_TURN = math.radians(60.0)  # [rad] a sharper turn ends a run (it becomes a blended corner)
MAX_RUN_MOVE = 5.0  # [mm] a longer line ends a run (it stays a line)
MIN_RUN_MOVES = 3  # fewer moves are not fitted
TINY_MOVE = 1.0  # [tolerances] a move this short joins a long line's run (to be merged into it)
MAX_RUN_POINTS = 4000  # longer runs are fitted in pieces
FIT_ROUNDS = 30
SAMPLES_PER_MOVE = 6  # spline samples per data interval for the deviation check
START_WEIGHT = 1e9  # stiffest third-difference penalty tried
MIN_WEIGHT = 1e-6  # least penalty (nearly interpolating)
PENALTY_STENCIL = (-1.0, 3.0, -3.0, 1.0)  # third differences of the control points (jerk)
DEGREE = 5  # quintic: the third derivative (the jerk term) is continuous
_BW = max(DEGREE, len(PENALTY_STENCIL) - 1)  # bandwidth of the normal equations
WEIGHT_STEP = 0.3  # the bisection stops when the bracket is this narrow (ratio)
FIT_MARGIN = 0.98  # the samples' deviation must stay this far under the tolerance
MOVES_PER_SPAN = 1.0  # data moves per (uniform) knot span
RETRY_MOVES_PER_SPAN = 0.5  # a run no spline of MOVES_PER_SPAN fits is tried with more spans
MERGE_MAX = 200  # moves merged into one line at most
LEFTOVER_SHARE = 0.5  # share of the tolerance a merge of moves no spline fits may use

Item = tuple[int, int, Curve, float]


class FittedSpline(Nurbs):
    """A quintic B-spline fitted to a run of G1 moves (a NURBS with unit weights)."""

    fitted = True
    _LENGTH_GRID_PER_SPAN = 4  # one span per programmed move: short and nearly straight

    def __init__(
        self,
        knots: np.ndarray,
        points: np.ndarray,
        moves: int,
        deviation: float,
        dev_u: np.ndarray,
        dev: np.ndarray,
    ) -> None:
        super().__init__(DEGREE, knots, points)
        self.moves = moves
        self.deviation = deviation
        self._dev_u, self._dev = dev_u, dev

    def deviation_between(self, u0: float, u1: float) -> float:
        """Largest measured distance to the polyline for parameters in [u0, u1] (and next to it)."""
        k0 = max(0, int(np.searchsorted(self._dev_u, u0)) - 1)
        k1 = min(len(self._dev), int(np.searchsorted(self._dev_u, u1, side="right")) + 1)
        # the samples are coarse (a few per move): allow for the maximum between them
        return 1.05 * float(np.max(self._dev[k0:k1])) if k1 > k0 else self.deviation


def _runs(segments: list, breaks: set[int], tol_of: Callable, max_move: float) -> list:
    """Maximal runs [i0, i1] of feed lines in G64 with one feed and tolerance, and gentle turns.

    Lines longer than ``max_move`` join a run only through a tiny neighbour (``TINY_MOVE``
    tolerances or shorter, at any turn), which can then be merged into them; a long line alone
    is a run of one move.
    """
    runs = []
    i = 0
    n = len(segments)

    def ok(seg) -> bool:
        return (
            isinstance(seg.curve, Line)
            and seg.kind.value == "feed"
            and seg.path_mode.value == "G64"
            and getattr(seg, "naive_tolerance", None) != 0.0  # G64 Q0: the moves stay
        )

    def long(seg) -> bool:
        return seg.curve.length > max_move

    def tiny(seg) -> bool:
        return seg.curve.length <= TINY_MOVE * tol_of(seg)

    while i < n:
        if not ok(segments[i]):
            i += 1
            continue
        j = i
        while j + 1 < n and j not in breaks and ok(segments[j + 1]):
            a, b = segments[j], segments[j + 1]
            if a.feed != b.feed or tol_of(a) != tol_of(b) or _q(a) != _q(b):
                break
            if long(a) or long(b):
                if not ((long(a) and tiny(b)) or (tiny(a) and long(b))):
                    break
            elif float(np.dot(a.curve.direction, b.curve.direction)) < math.cos(MAX_RUN_TURN):
                break
            j += 1
        runs.append((i, j))
        i = j + 1
    return runs


def _q(seg) -> float | None:
    return getattr(seg, "naive_tolerance", None)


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
        items.extend(_merge_run(segments, i0, i1, FIT_SHARE * tol_of(segments[i0])))
    items.extend(_singles(last + 1, len(segments) - 1, segments))
    return items


def _merge_run(segments: list, i0: int, i1: int, q: float) -> list[Item]:
    """Greedy merge of the lines i0..i1: each merged line keeps the skipped points within q."""
    if _q(segments[i0]) is not None:
        q = min(q, float(_q(segments[i0])))  # G64 Q, within the share of P
    pts = _points(segments, i0, i1)
    items: list[Item] = []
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
    return items


def _dist_to_chord(x: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """Largest distance of the points x to the chord p–q (inf where one lies behind an end)."""
    d = q - p
    L2 = float(d @ d)
    along = (x - p) @ d
    if L2 <= 0 or np.any(along < -1e-12) or np.any(along > L2 + 1e-12):
        return math.inf  # a point behind an end: not a run along one line
    return float(np.max(segment_distances(x, p, q)))


def compress_runs(segments: list, breaks: set[int], tol_of: Callable) -> list[Item]:
    """Fit each run of short lines by a quintic spline within FIT_SHARE_SPLINE of the tolerance."""
    items: list[Item] = []
    last = -1
    for i0, i1 in _runs(segments, breaks, tol_of, MAX_RUN_MOVE):
        items.extend(_singles(last + 1, i0 - 1, segments))
        last = i1
        # long lines (joined through tiny moves) are not fitted: the short pieces between them
        # are, where long enough; the rest is merged with the long lines next to it
        pieces: list[tuple[int, int, bool]] = []  # (first, last, fit it)
        a = i0
        for i in range(i0, i1 + 1):
            if segments[i].curve.length > MAX_RUN_MOVE:
                if i > a:
                    pieces.append((a, i - 1, i - a >= MIN_RUN_MOVES))
                pieces.append((i, i, False))
                a = i + 1
        if a <= i1:
            pieces.append((a, i1, i1 - a + 1 >= MIN_RUN_MOVES or a == i0))
        acc = -1  # first move of the pending merge range
        for p0, p1, fit in pieces:
            if not fit:
                acc = p0 if acc < 0 else acc
                continue
            if acc >= 0:
                items.extend(_leftover(segments, acc, p0 - 1, tol_of))
                acc = -1
            start = p0
            while start <= p1:
                stop = min(p1, start + MAX_RUN_POINTS - 1)
                items.extend(_fit_or_split(segments, start, stop, tol_of))
                start = stop + 1
        if acc >= 0:
            items.extend(_leftover(segments, acc, i1, tol_of))
    items.extend(_singles(last + 1, len(segments) - 1, segments))
    return items


def _fit_or_split(segments: list, i0: int, i1: int, tol_of: Callable) -> list[Item]:
    """Fit moves i0..i1; where no spline fits, split at the sharpest inner turn and try again."""
    if i1 - i0 + 1 < MIN_RUN_MOVES:
        return _leftover(segments, i0, i1, tol_of)
    pts, tol = _points(segments, i0, i1), FIT_SHARE_SPLINE * tol_of(segments[i0])
    fit = fit_polyline(pts, tol)
    if fit is None:
        # moves of very different lengths, or turns whose chords sag by a good share of the
        # tolerance: one uniform span per move cannot follow them, twice as many can
        fit = fit_polyline(pts, tol, RETRY_MOVES_PER_SPAN)
    if fit is not None:
        return [(i0, i1, fit, fit.deviation)]
    if i1 - i0 + 1 < 2 * MIN_RUN_MOVES:
        return _leftover(segments, i0, i1, tol_of)
    d = np.array([segments[i].curve.direction for i in range(i0, i1 + 1)])
    cos = np.sum(d[:-1] * d[1:], axis=1)
    lo, hi = MIN_RUN_MOVES - 1, len(cos) - MIN_RUN_MOVES
    k = lo + int(np.argmin(cos[lo : hi + 1])) if hi >= lo else len(cos) // 2
    return _fit_or_split(segments, i0, i0 + k, tol_of) + _fit_or_split(
        segments, i0 + k + 1, i1, tol_of
    )


def _leftover(segments: list, i0: int, i1: int, tol_of: Callable) -> list[Item]:
    """Moves no spline fits: near-collinear ones merged within LEFTOVER_SHARE of the tolerance."""
    if LEFTOVER_SHARE <= 0:
        return _singles(i0, i1, segments)
    return _merge_run(segments, i0, i1, LEFTOVER_SHARE * tol_of(segments[i0]))


def _knot_vector(inner: np.ndarray) -> np.ndarray:
    return np.concatenate(([0.0] * (DEGREE + 1), inner, [1.0] * (DEGREE + 1)))


def _banded(A: sp.spmatrix, nb: int) -> np.ndarray:
    """Upper banded storage of a symmetric sparse matrix for ``solveh_banded``."""
    n = A.shape[0]
    dense = A.toarray()  # small (the inner coefficients); its diagonals are A's entries
    ab = np.zeros((nb + 1, n))
    for k in range(nb + 1):
        ab[nb - k, k:] = np.diagonal(dense, k)
    return ab


def _csr_column(B: sp.csr_array, j: int) -> np.ndarray:
    """Column j of the CSR matrix B, dense (its entries added onto 0.0)."""
    out = np.zeros(B.shape[0])
    at = np.flatnonzero(B.indices == j)
    rows = np.searchsorted(B.indptr, at, side="right") - 1
    np.add.at(out, rows, B.data[at])
    return out


class _Fitter:
    """Penalized least squares of a clamped B-spline with fixed ends.

    Normal equations (BᵀB + DᵀWD) c = Bᵀp + DᵀW d in symmetric banded form; DᵀWD
    is assembled from the penalty stencil directly.
    """

    def __init__(self, t: np.ndarray, pts: np.ndarray, kv: np.ndarray) -> None:
        nc = len(kv) - DEGREE - 1
        D = BSpline.design_matrix(t, kv, DEGREE)
        self.nc, self.pts = nc, pts
        # the fixed end coefficients' share: column j of B times the end point (as the sparse
        # product, + 0.0 turning its -0.0 into the +0.0 that product starts from)
        rhs = pts - (_csr_column(D, 0)[:, None] * pts[0] + 0.0)
        rhs = rhs - (_csr_column(D, nc - 1)[:, None] * pts[-1] + 0.0)
        fast = design_normal_equations(D.indptr, D.indices, D.data, rhs, nc, _BW)
        if fast is not None:
            self.btb, self.btr = fast
        else:
            Bi = D.tocsc()[:, 1 : nc - 1]
            self.btb = _banded((Bi.T @ Bi).tocsc(), _BW)
            self.btr = np.asarray(Bi.T @ rhs)
        c = np.asarray(PENALTY_STENCIL)
        self.c = c
        self.nw = nc - len(c) + 1
        # the fixed end coefficients' share of each penalty row: d_r = -(D[r,0] p0 + D[r,-1] pn)
        self.d = np.zeros((self.nw, 3))
        self.d[0] -= c[0] * pts[0]
        self.d[-1] -= c[-1] * pts[-1]

    def solve(self, w: np.ndarray) -> np.ndarray:
        fast = penalty_system(self.btb, self.btr, w, self.c, self.d, self.nc, _BW)
        ab, b = fast if fast is not None else self._system(w)
        inner = solveh_banded(ab, b, check_finite=False)
        return np.vstack([self.pts[0], inner, self.pts[-1]])

    def _system(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The penalized normal equations (banded matrix, right side) in numpy: the reference of
        ``deboor.penalty_system``."""
        nc, c, m = self.nc, self.c, len(self.c)
        ab = self.btb.copy()  # ab[_BW - k, j] = A[j - k, j] for the inner unknowns 1..nc-2
        full = np.zeros((_BW + 1, nc))  # DᵀWD on all coefficients, same storage
        for k in range(m):
            for q in range(m - k):
                # rows r couple coefficient r+q with r+q+k with weight w_r c_q c_{q+k}
                full[_BW - k, q + k : q + k + len(w)] += w * c[q] * c[q + k]
        ab += full[:, 1 : nc - 1]
        b = self.btr.copy()
        wd = w[:, None] * self.d
        nw = len(w)
        for q in range(m):
            # coefficient r+q is inner index r+q-1: rows r with 0 <= r+q-1 < nc-2 (one each)
            r0, r1 = max(0, 1 - q), min(nw, nc - 1 - q)
            if r1 > r0:
                b[r0 + q - 1 : r1 + q - 1] += c[q] * wd[r0:r1]
        return ab, b


def _samples(
    t: np.ndarray, pts: np.ndarray, tol: float, only: np.ndarray | None = None, fine: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(parameters, data interval) of the samples at which a fit's deviation is measured.

    Coarse: a few samples per interval, for the fitting rounds. ``fine``: samples 2 % of the
    tolerance apart in arc length (the distance is 1-Lipschitz, so the true maximum is within
    1 % of the tolerance of the samples'), on the intervals ``only``.
    """
    n = len(t) - 1
    L = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if fine:
        per = np.clip(np.ceil(L / (0.02 * tol)), SAMPLES_PER_MOVE, 4000).astype(int)
    else:
        per = np.clip(np.ceil(2.0 * np.sqrt(L / tol)), SAMPLES_PER_MOVE, 256).astype(int)
    if only is not None:
        per = np.where(only, per, 0)
    seg = np.repeat(np.arange(n), per)
    frac = (np.arange(len(seg)) - np.repeat(np.cumsum(per) - per, per)) / np.repeat(per, per)
    ts = np.concatenate([t[seg] + frac * (t[seg + 1] - t[seg]), t[-1:]])
    return ts, np.concatenate([seg, [n - 1]])


def _near_segments(seg: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) (n, 5, 3) of each sample's data interval and the two either side."""
    k = np.clip(seg[:, None] + np.arange(-2, 3)[None, :], 0, len(pts) - 2)
    return pts[k], pts[k + 1]


def _deviation(
    spl: BSpline,
    ts: np.ndarray,
    seg: np.ndarray,
    pts: np.ndarray,
    near: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Spline-to-polyline distance at the samples (against their interval and two either side);
    ``near``: :func:`_near_segments` of (seg, pts), where the caller reuses it (numpy only: the
    compiled kernel reads the polyline itself, with the same float operations)."""
    x = spl(ts)
    fast = polyline_distances(x, seg, pts, 2)
    if fast is not None:
        return fast
    return _deviation_reference(x, seg, pts, near)


def _deviation_reference(
    x: np.ndarray,
    seg: np.ndarray,
    pts: np.ndarray,
    near: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """:func:`_deviation` of the spline points ``x`` in numpy (the compiled kernel's reference)."""
    a, b = _near_segments(seg, pts) if near is None else near
    return segment_distances(x[:, None, :], a, b).min(axis=1)


FIT_CACHE_SIZE = 512  # fits kept for a repeated run (the lazy path's overlap smooths it again)
_fit_cache: OrderedDict[tuple, FittedSpline | None] = OrderedDict()
_fit_cache_lock = threading.Lock()


def fit_polyline(
    pts: np.ndarray, tol: float, moves_per_span: float = MOVES_PER_SPAN
) -> FittedSpline | None:
    """A clamped quintic B-spline through the ends of ``pts`` within ``tol`` of the polyline.

    See the module docstring; None where no penalty down to ``MIN_WEIGHT`` fits. The last
    ``FIT_CACHE_SIZE`` results are kept by the exact bytes of ``pts``, ``tol`` and
    ``moves_per_span``: a window of the lazy path smooths the last run of the window before it
    again (its overlap), and gets that window's fit (the same object: a fit is not changed after
    it is made).
    """
    pts = np.ascontiguousarray(pts, dtype=float)
    key = (pts.shape, pts.tobytes(), float(tol), float(moves_per_span))
    with _fit_cache_lock:
        if key in _fit_cache:
            _fit_cache.move_to_end(key)
            return _fit_cache[key]
    fit = _fit_polyline(pts, tol, moves_per_span)
    with _fit_cache_lock:
        _fit_cache[key] = fit
        while len(_fit_cache) > FIT_CACHE_SIZE:
            _fit_cache.popitem(last=False)
    return fit


def _fit_polyline(
    pts: np.ndarray, tol: float, moves_per_span: float = MOVES_PER_SPAN
) -> FittedSpline | None:
    """:func:`fit_polyline` without the cache."""
    chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = float(np.sum(chord))
    n = len(pts) - 1
    if n < MIN_RUN_MOVES or total <= 0 or tol <= 0 or np.any(chord <= 0):
        return None
    t = np.concatenate(([0.0], np.cumsum(chord))) / total
    t[-1] = 1.0
    spans = max(4, int(math.ceil(n / moves_per_span)))
    kv = _knot_vector(np.linspace(0.0, 1.0, spans + 1)[1:-1])  # uniform: the penalty is ∫|C‴|²
    fitter = _Fitter(t, pts, kv)
    ts, seg = _samples(t, pts, tol)  # the coarse samples, the same for every penalty
    # their data intervals, the same for every penalty too (for the numpy form only)
    intervals = None if HAVE_NUMBA else _near_segments(seg, pts)
    lim = FIT_MARGIN * tol

    def attempt(weight: float, fine: bool):
        """(control points, ok, worst deviation, deviations) for one uniform penalty."""
        try:
            ctrl = fitter.solve(np.full(fitter.nw, weight))
        except (ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(ctrl)):
            return None
        spl = BSpline(kv, ctrl, DEGREE)
        dev = _deviation(spl, ts, seg, pts, intervals)
        ok = bool(np.all(dev <= lim))
        worst = float(np.max(dev))
        if ok and fine:
            near = np.zeros(n, dtype=bool)
            near[seg[dev > 0.8 * lim]] = True
            if np.any(near):
                fts, fseg = _samples(t, pts, tol, only=near, fine=True)
                fdev = _deviation(spl, fts, fseg, pts)
                ok = bool(np.all(fdev <= tol))
                worst = max(worst, float(np.max(fdev)))
        return ctrl, ok, worst, dev

    # the stiffest uniform penalty that keeps the fit within the tolerance (bisection in log w)
    lo, hi = math.log(MIN_WEIGHT), math.log(START_WEIGHT)
    best = attempt(START_WEIGHT, True)
    if best is None:
        return None
    if not best[1]:
        best = attempt(MIN_WEIGHT, True)
        if best is None or not best[1]:
            return None
        for _ in range(FIT_ROUNDS):
            mid = 0.5 * (lo + hi)
            res = attempt(math.exp(mid), False)
            if res is not None and res[1]:
                lo = mid
            else:
                hi = mid
            if hi - lo < math.log(1.0 / WEIGHT_STEP):
                break
        res = attempt(math.exp(lo), True)
        if res is not None and res[1]:
            best = res
    ctrl, _, worst, dev = best
    try:
        return FittedSpline(kv, ctrl, n, worst, ts, dev)
    except Exception:  # noqa: BLE001 - a degenerate fit stays as lines
        return None
