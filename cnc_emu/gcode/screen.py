"""The figures of every programmed move that the lazy path's load screen decides on.

:func:`screen_items` gives a :class:`~cnc_emu.gcode.program.MoveScreen` of a program's items:
per item its kind, the *chord* that decides whether its segment is certainly kept, a length
estimate and its feed. The interpreter computes it once its items are final (``Program.screen``),
so that loading the program (:func:`cnc_emu.geometry.lazy_path._deferred_program`) screens every
move by numpy masks and builds only the moves the screen cannot vouch for.

The figures are raw: the chord is NaN where only building the segment can tell (an end that is
not finite, an arc or a NURBS whose data its curve's constructor might reject), and the length
thresholds (``2 * MIN_LENGTH`` and below :data:`HUGE`) are the reader's. The checks here are the
constructors' of :class:`~cnc_emu.geometry.curves.Arc` and ``Nurbs`` with margins, in plain float
arithmetic: a move they pass, and whose chord the reader accepts, certainly builds and is kept.
"""

from __future__ import annotations

import itertools
import math
import operator
from collections.abc import Sequence

import numpy as np

from cnc_emu.gcode.program import (
    ArcMove,
    Item,
    LineMove,
    MoveScreen,
    NurbsMove,
    RapidMove,
    StraightRecord,
)

HUGE = 1e150  # [mm] beyond this a chord may overflow in the curves' own arithmetic
_NAN = math.nan


def line_chord(it: LineMove | RapidMove) -> float:
    """``math.dist`` of a straight move's ends where they are 3 finite numbers each, else
    NaN."""
    a, b = it.start, it.end
    try:
        if len(a) != 3 or len(b) != 3:
            return _NAN
        d = math.dist(a, b)
        # finite: (a0 + a1) + a2 is Line's own check of a point (the sum of both may overflow
        # only where they are finite: then the reader builds it)
        ok = math.isfinite(a[0] + a[1] + a[2] + b[0] + b[1] + b[2])
    except (TypeError, ValueError, IndexError):
        return _NAN
    return d if ok else _NAN


def _bounded(values: Sequence[float]) -> bool:
    """Every value a number of magnitude below 1e300 (a sum of a few of them stays finite)."""
    try:
        return math.fsum(map(abs, values)) < 1e300  # (an inf or a nan: inf, nan or overflow)
    except (TypeError, ValueError, OverflowError):
        return False


def arc_figures(it: ArcMove) -> tuple[float, float]:
    """(chord, length estimate: the mean-radius helix, at least the chord) of an arc whose
    :class:`Arc` certainly builds once its chord is long enough; (NaN, 0.0) where only
    building it can tell."""
    try:
        p0, p1, c, n = it.start, it.end, it.center, it.normal
        if len(p0) != 3 or len(p1) != 3 or len(c) != 3 or len(n) != 3:
            return _NAN, 0.0
        if not _bounded((*p0, *p1, *c, *n)) or type(it.turns) is not int or it.turns == 0:
            return _NAN, 0.0
        chord = math.dist(p0, p1)
        nn = math.hypot(*n)
        if not (chord < HUGE and 1e-100 < nn < HUGE):
            return _NAN, 0.0
        nx, ny, nz = n[0] / nn, n[1] / nn, n[2] / nn
        rx, ry, rz = p0[0] - c[0], p0[1] - c[1], p0[2] - c[2]
        full = math.hypot(rx, ry, rz)
        h0 = rx * nx + ry * ny + rz * nz
        rx, ry, rz = rx - nx * h0, ry - ny * h0, rz - nz * h0
        radius = math.hypot(rx, ry, rz)
        # Arc computes the same in numpy: only rounding (a few ulp of |p0 - c|) apart
        if not (radius > 1e-9 * full and full < HUGE):
            return _NAN, 0.0
        qx, qy, qz = p1[0] - c[0], p1[1] - c[1], p1[2] - c[2]
        h1 = qx * nx + qy * ny + qz * nz
        qx, qy, qz = qx - nx * h1, qy - ny * h1, qz - nz * h1
        e2 = (ny * rz - nz * ry, nz * rx - nx * rz, nx * ry - ny * rx)
        ang = math.atan2(qx * e2[0] + qy * e2[1] + qz * e2[2], qx * rx + qy * ry + qz * rz)
        ccw = ang % (2 * math.pi) or 2 * math.pi
        turns = it.turns
        sweep = (
            ccw + 2 * math.pi * (abs(turns) - 1)
            if turns > 0
            else ((2 * math.pi - ccw or 2 * math.pi) + 2 * math.pi * (abs(turns) - 1))
        )
        r_mean = 0.5 * (radius + math.hypot(qx, qy, qz))
        # the length is at least the chord: the estimate only informs
        return chord, max(math.hypot(r_mean * sweep, (h1 - h0)), chord)
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return _NAN, 0.0


def nurbs_figures(it: NurbsMove) -> tuple[float, float]:
    """(chord of the end control points, control polygon length) of a NURBS whose
    :class:`Nurbs` certainly builds (the checks of its constructor, with margins) and is kept
    once that chord is long enough (a (nearly) closed curve: its length decides, so it is
    built); (NaN, 0.0) where only building it can tell."""
    try:
        p, kv, pts, w = it.degree, it.knots, it.points, it.weights
        if type(p) is not int or p < 1:
            return _NAN, 0.0
        n = len(pts)
        if n < p + 1 or len(w) != n or len(kv) != n + p + 1 or set(map(len, pts)) != {3}:
            return _NAN, 0.0
        # every number finite (an inf or a nan makes the sum inf or nan), the weights positive
        if not (sum(map(abs, itertools.chain(kv, w, *pts))) < HUGE and min(w) > 0):
            return _NAN, 0.0
        k0, k1 = kv[0], kv[-1]
        span = k1 - k0
        if not span > 1e-290:
            return _NAN, 0.0
        head, tail = kv[: p + 1], kv[n:]
        if min(head) != k0 or max(head) != k0 or min(tail) != k1 or max(tail) != k1:
            return _NAN, 0.0  # not clamped (normalized, the end knots are then exactly 0 and 1)
        # the inner knots: strictly inside, non-decreasing, runs ≤ p, and distinct knots far
        # enough apart that normalizing them cannot make them equal
        gap = 1e-9 * span
        mid = kv[p : n + 1]
        if min(map(operator.sub, mid[1:], mid[:-1])) < gap:  # (else all distinct: runs of 1)
            prev, run = k0, p + 1
            for x in kv[p + 1 : n]:
                if x == prev:
                    run += 1
                    if run > p:
                        return _NAN, 0.0
                elif x - prev >= gap:
                    run = 1
                else:
                    return _NAN, 0.0
                prev = x
            if k1 - prev < gap:
                return _NAN, 0.0
        # (the coordinates' sum is below HUGE: so are the chord and the polygon)
        return math.dist(pts[0], pts[-1]), sum(map(math.dist, pts, pts[1:]))
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return _NAN, 0.0


def screen_items(items: tuple[Item, ...], straight: StraightRecord | None = None) -> MoveScreen:
    """The :class:`MoveScreen` of ``items``: the G1 moves of ``straight`` (a record bound to
    these very items) from its columns at once, every other item one by one (with no record:
    all of them; the same figures)."""
    n = len(items)
    kind = np.zeros(n, dtype=np.uint8)
    chord = np.full(n, _NAN)
    est = np.zeros(n)
    feed = np.zeros(n)
    rest: Sequence[int] = range(n)
    if straight is not None and straight.items is items and n:
        vals = np.frombuffer(straight.values, dtype=float).reshape(-1, 4)
        idx = vals[:, 0].astype(np.intp)
        # line_chord's figures: the chord where the coordinate sum is finite
        d = np.where(np.isfinite(vals[:, 2]), vals[:, 1], _NAN)
        kind[idx] = MoveScreen.LINE
        chord[idx] = d
        est[idx] = d
        feed[idx] = vals[:, 3]
        rest = np.flatnonzero(kind == MoveScreen.OTHER).tolist()
    rapid_at: list[int] = []
    for i in rest:
        it = items[i]
        t = type(it)
        if t is RapidMove:
            chord[i] = est[i] = c = line_chord(it)
            kind[i] = MoveScreen.RAPID
            if c == c:  # (not NaN: 3 finite numbers at each end)
                rapid_at.append(i)
            continue
        if t is LineMove:
            chord[i] = est[i] = line_chord(it)
            kind[i] = MoveScreen.LINE
        elif t is NurbsMove:
            chord[i], est[i] = nurbs_figures(it)
            kind[i] = MoveScreen.NURBS
        elif t is ArcMove:
            chord[i], est[i] = arc_figures(it)
            kind[i] = MoveScreen.ARC
        else:
            continue  # a dwell, an event (or what only building can tell): chord NaN
        try:
            feed[i] = it.feed
        except (TypeError, ValueError):  # not a number: its segment tells
            chord[i] = _NAN
    rapids = [items[i] for i in rapid_at]
    return MoveScreen(
        items, kind, chord, est, feed, np.array(rapid_at, dtype=np.intp), rapid_directions(rapids)
    )


def rapid_directions(rapids: Sequence[RapidMove]) -> np.ndarray:
    """|unit direction| (rows) of rapids with finite ends, by the same float operations as
    their :class:`Line`'s ``direction`` (element-wise ones on all rapids at once, the squared
    length by the same 3-vector product per rapid): the machine's axis limits then give each
    rapid's speed as its segment's (a zero-length one: NaN)."""
    if not rapids:
        return np.zeros((0, 3))
    ends = np.array([(*r.start, *r.end) for r in rapids], dtype=float)
    d = ends[:, 3:] - ends[:, :3]
    length = np.sqrt(np.array([float(row @ row) for row in d]))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(d / length[:, None])
