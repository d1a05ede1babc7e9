"""Corner smoothing under G64: blends at corners, merged collinear runs, compressed G1 runs.

Three modes (``[planning] smoothing`` in the machine TOML):

- ``"blend"``: LinuxCNC's naive CAM detector first (``G64 P Q``: runs of G1 moves whose points
  stay within Q of the line through their ends become that line, Q defaulting to P), then every
  corner gets a curvature-continuous quintic blend (``cnc_emu.geometry.blend``). The merge may use
  at most half of P, the blend the rest, so the path never leaves P.
- ``"compress"``: runs of short G1 moves are fitted by one C⁴ quintic B-spline within 0.95 P of
  the programmed polyline (as CNC "compressors" such as Siemens COMPCAD or Fanuc nano smoothing
  do); moves no spline fits are merged where near-collinear (within P/2), then every corner is
  blended.
- ``"off"``: no geometry is added; the planners cap the feed at each corner.

What is blended: non-stop junctions in G64 between feed moves that are lines, non-spiral arcs or
fitted splines, where the tangent turns by more than ``TANGENT_ANGLE`` or (at a tangent join) the
curvature vector jumps. Not blended: exact stops (G61, G61.1), dwells, pauses, rapids, reversals
(turns ≥ ``MAX_TURN``), user NURBS (G5.x, G6.2) and spiral arcs. A blend uses at most
``SHARE`` of each neighbour (so consecutive blends never overlap, however short the moves); its
deviation from the programmed corner is measured on the blend itself and the blend is shrunk until
it is within its tolerance. Next to a fitted spline or a merged line the blend is measured against
the programmed moves it stands for (``DIRECT_MARGIN`` of P), not the spline's own deviation added
to the blend's. Where no blend fits, the junction stays a corner with today's cap.

Corner clusters: a short item (at most ``CLUSTER_MOVES`` moves and ``CLUSTER_LENGTH`` tolerances
long) between two blended corners inside one G1 run (so that the lazy path's windows, which start
only where no run continues, see the same clusters) is replaced, together with both blends, by one
blend from the item before to the item after, measured against the programmed moves, where that
blend's peak |C‴| is lower: at sharp corners within a small P the feed is held by the v³|C‴| jerk
term, and a short neighbour limits each blend to half of it.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from cnc_emu.config import SMOOTHING_MODES
from cnc_emu.errors import GeometryError
from cnc_emu.geometry.blend import blend_lambda, g2_blend
from cnc_emu.geometry.compress import MAX_RUN_MOVE, _runs, compress_runs, merge_collinear
from cnc_emu.geometry.curves import (
    Arc,
    ArrayLike,
    Curve,
    Line,
    _as_u,
    s_derivatives,
    segment_distances,
)
from cnc_emu.geometry.deboor import clamp, polyline_distances

TANGENT_ANGLE = 1e-4  # [rad] as in the Path: smaller turns are tangent joins
MAX_TURN = math.radians(170.0)  # [rad] near-reversals are not blended (a hairpin: a stop anyway)
SHARE = 0.5  # of each neighbour's length a blend may use
CURVATURE_JUMP = 1e-3  # [1/mm] a tangent join with a larger |Δ(κN)| is blended
DEV_SAMPLES = 41  # points on a blend where its deviation is measured
MIN_TRIM = 1e-6  # [mm] smaller blends are not worth it
DIRECT_CHECK = True  # blends next to fitted or merged items: measured against the program
DIRECT_MARGIN = 0.97  # share of the tolerance such a blend's samples may use
DIRECT_STEP = 0.05  # [tolerances] largest spacing of those samples
CLUSTER_MOVES = 4  # programmed moves in a short item a cluster blend may replace (0: none)
CLUSTER_LENGTH = 20.0  # [tolerances] a longer item is not replaced by a cluster blend
CLUSTER_GAIN = 1.0  # a cluster blend must bring the peak |C‴| below this share of the old one
MIN_SPEED_RATIO = 0.2  # a blend whose parametric speed dips below this share is rejected


# -- trimming the neighbours ------------------------------------------------------------------


class SubCurve(Curve):
    """The piece u ∈ [u0, u1] of another curve (same parameter, same derivatives)."""

    def __init__(self, base: Curve, u0: float, u1: float) -> None:
        if not u1 > u0:
            raise GeometryError("empty sub-curve")
        self.base = base
        self._u0, self._u1 = float(u0), float(u1)

    @property
    def interval(self) -> tuple[float, float]:
        return (self._u0, self._u1)

    def derivatives(self, u: ArrayLike, n: int = 3) -> list[np.ndarray]:
        return self.base.derivatives(clamp(_as_u(u), self._u0, self._u1), n)

    def speed(self, u: ArrayLike) -> np.ndarray:
        """The base curve's ‖C′(u)‖ (a NURBS base: its compiled pass, not the derivatives)."""
        return self.base.speed(clamp(_as_u(u), self._u0, self._u1))

    def breakpoints(self) -> np.ndarray:
        b = self.base.breakpoints()
        return b[(b > self._u0) & (b < self._u1)]


def _trim_line(c: Line, s0: float, s1: float) -> Line:
    return Line(c.p0 + s0 * c.direction, c.p0 + s1 * c.direction)


def _trim_arc(c: Arc, s0: float, s1: float) -> Arc:
    """The arc between arc lengths s0 < s1 (non-spiral arcs: u is arc length)."""
    w = c.sweep / c._len
    rh = c.height / c._len
    th = s0 * w
    out = copy.copy(c)
    out.e1 = math.cos(th) * c.e1 + math.sin(th) * c.e2
    out.e2 = np.cross(c.normal, out.e1)
    out._base = c._base + s0 * rh * c.normal
    out.center = out._base
    out.sweep = (s1 - s0) * w
    out.height = (s1 - s0) * rh
    out._len = s1 - s0
    out.__dict__ = dict(out.__dict__)
    out.__dict__["_length"] = out._len
    out.__dict__.pop("_grid", None)
    out._p_end = c(s1)[0]
    return out


def trim(curve: Curve, s0: float, s1: float) -> Curve:
    """The piece of ``curve`` between local arc lengths s0 < s1."""
    if isinstance(curve, Line):
        return _trim_line(curve, s0, s1)
    if isinstance(curve, Arc) and not curve.spiral:
        return _trim_arc(curve, s0, s1)
    u0, u1 = curve.u_at_length(np.array([s0, s1]))
    base = curve.base if isinstance(curve, SubCurve) else curve
    return SubCurve(base, float(u0), float(u1))


def blendable(curve: Curve) -> bool:
    """Curves a blend may trim: lines, non-spiral arcs and fitted splines."""
    if isinstance(curve, Line):
        return True
    if isinstance(curve, Arc):
        return not curve.spiral
    return bool(getattr(curve, "fitted", False)) or bool(
        isinstance(curve, SubCurve) and getattr(curve.base, "fitted", False)
    )


# -- one blend --------------------------------------------------------------------------------


def _frame(curve: Curve, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, unit tangent and curvature vector at local arc length s."""
    if isinstance(curve, Line):  # parametrized by arc length: the same values, no arrays
        u0 = min(max(float(s), 0.0), curve.length)
        return curve.p0 + u0 * curve.direction, curve.direction.copy(), np.zeros(3)
    u = curve.u_at_length(np.array([s]))
    d = curve.derivatives(u, 3)
    c1, c2, _ = s_derivatives(d)
    return d[0][0], c1[0], c2[0]


def _dist_to_polyline(x: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of each point of x (n, 3) to the polyline poly (m, 3): compiled where numba is
    installed (``deboor.polyline_distances`` over every interval: the same bits)."""
    half = (len(poly) - 1) // 2
    fast = polyline_distances(x, np.full(len(x), half), poly, half + 1)
    if fast is not None:
        return fast
    return segment_distances(x[:, None, :], poly[None, :-1], poly[None, 1:]).min(axis=1)


def _removed_polyline(a: Curve, b: Curve, da: float, db: float) -> np.ndarray:
    """The programmed path that a blend trimming da of ``a`` and db of ``b`` replaces."""

    def piece(c: Curve, s0: float, s1: float) -> np.ndarray:
        if isinstance(c, Line):
            return c(c.u_at_length(np.array([s0, s1])))
        n = 33
        return c(c.u_at_length(np.linspace(s0, s1, n)))

    pa = piece(a, a.length - da, a.length)
    pb = piece(b, 0.0, db)
    return np.vstack([pa, pb[1:]])


@dataclass(frozen=True, slots=True)
class Blend:
    curve: Curve
    trim_a: float  # [mm] taken off the end of the incoming curve
    trim_b: float  # [mm] taken off the start of the outgoing curve
    deviation: float  # [mm] measured max distance to the programmed corner


def corner_blend(
    a: Curve,
    b: Curve,
    tolerance: float,
    avail_a: float,
    avail_b: float,
    used: Callable[[float, float], float] | None = None,
    programmed: Callable[[float, float], np.ndarray] | None = None,
) -> Blend | None:
    """The G2 blend at the join a → b within ``tolerance``, or None where none fits.

    ``used(da, db)``: the part of the tolerance that the neighbours already use (a fitted spline's
    own deviation) where the blend trims ``da`` off ``a`` and ``db`` off ``b``.
    ``programmed(da, db)``: the programmed polyline the trimmed pieces stand for (where a or b is
    a fitted spline or a merged line); the blend is then measured against it directly, with all
    of the tolerance (``used`` is not needed).
    """
    if tolerance <= 0 or avail_a < MIN_TRIM or avail_b < MIN_TRIM:
        return None
    ta, tb = a.end_tangent(), b.start_tangent()
    turn = math.acos(float(np.clip(np.dot(ta, tb), -1.0, 1.0)))
    if turn >= MAX_TURN:
        return None
    # line–line estimate: deviation ≈ c·d·sin θ with c ≈ 0.2; start from the tolerance's d
    est = tolerance / max(0.1 * math.sin(min(turn, math.pi / 2)), 1e-3)
    d = min(avail_a, avail_b, est)
    if turn < TANGENT_ANGLE:  # a curvature jump at a tangent join: short transition
        d = min(avail_a, avail_b, 10.0 * tolerance**0.5)
    da, db = d, d
    for _ in range(12):
        if min(da, db) < MIN_TRIM:
            return None
        if programmed is None:
            tol = tolerance - (used(da, db) if used is not None else 0.0)
        else:  # all of it, less the sampling margin (the polyline's vertices are near the samples)
            tol = DIRECT_MARGIN * tolerance
        if tol <= 0:
            da, db = da * 0.5, db * 0.5
            continue
        pa, tpa, ka = _frame(a, a.length - da)
        pb, tpb, kb = _frame(b, db)
        # a cluster blend spans skipped moves: its reach follows the chord (≤ da + db otherwise)
        lam = blend_lambda(turn, max(0.5 * (da + db), 0.5 * float(np.linalg.norm(pb - pa))))
        curve = g2_blend(pa, tpa, ka, pb, tpb, kb, lam)
        n_dev = DEV_SAMPLES
        if programmed is not None:  # samples at most DIRECT_STEP·P apart (control polygon)
            poly_len = float(np.sum(np.linalg.norm(np.diff(curve.points, axis=0), axis=1)))
            n_dev = max(n_dev, min(4000, int(math.ceil(poly_len / (DIRECT_STEP * tolerance)))))
        x = curve(np.linspace(0.0, 1.0, n_dev))
        ref = _removed_polyline(a, b, da, db) if programmed is None else programmed(da, db)
        dev = float(np.max(_dist_to_polyline(x, ref)))
        if not math.isfinite(dev):
            return None
        if dev <= tol and _monotone(curve):
            return Blend(curve, da, db, dev)
        f = 0.97 * tol / dev if dev > tol else 0.5
        f = min(max(f, 0.05), 0.9)
        da, db = da * f, db * f
    return None


def _monotone(curve: Curve) -> bool:
    """The blend's speed never drops near zero (no cusp or loop)."""
    sp = curve.speed(np.linspace(0.0, 1.0, DEV_SAMPLES))
    return bool(np.min(sp) > MIN_SPEED_RATIO * np.max(sp))


# -- the pass over a program's segments ---------------------------------------------------------


@dataclass
class Smoothed:
    """The smoothed segments and where the originals went."""

    segments: list  # PathSegment
    start_of: list[int]  # new index where original segment i starts (len = originals + 1)
    end_of: list[int]  # new index of the last piece of original segment i
    blends: int = 0
    fitted_runs: int = 0
    fitted_moves: int = 0
    merged_moves: int = 0
    clusters: int = 0  # short items replaced, with the blends at their ends, by one blend


def _is_feed(seg) -> bool:
    return seg.kind.value == "feed"


def _is_blend_mode(seg) -> bool:
    return seg.path_mode.value == "G64"


def _used_near(item: tuple, at_end: bool, trim: float) -> float:
    """Tolerance a fitted or merged item already uses where a blend trims ``trim`` off it."""
    curve, used = item[2], item[3]
    if used <= 0 or not hasattr(curve, "deviation_between"):
        return used
    L = curve.length
    s0, s1 = (max(L - trim, 0.0), L) if at_end else (0.0, min(trim, L))
    u0, u1 = curve.u_at_length(np.array([s0, s1]))
    return curve.deviation_between(float(u0), float(u1))


def _programmed_near(
    segments: list,
    ia: tuple,
    ib: tuple,
    da: float,
    db: float,
    tol: float,
    skipped: tuple[int, int] | None = None,
) -> np.ndarray:
    """The programmed polyline around the join of items ia → ib that a blend trimming da off ia
    and db off ib may come near: the original moves at ia's end and ib's start covering at least
    the trimmed length (plus a margin of the tolerance), through the programmed corner, and the
    moves ``skipped`` (first, last) between them that a cluster blend replaces whole."""

    def piece(c: Curve, s0: float, s1: float) -> np.ndarray:
        if isinstance(c, Line):
            return c(c.u_at_length(np.array([s0, s1])))
        return c(c.u_at_length(np.linspace(s0, s1, 33)))

    def moves(i0: int, i1: int, need: float, at_end: bool) -> np.ndarray:
        idx = range(i1, i0 - 1, -1) if at_end else range(i0, i1 + 1)
        pts: list[np.ndarray] = []
        got = 0.0
        for i in idx:
            c = segments[i].curve
            p = piece(c, 0.0, c.length)
            pts.append(p[::-1] if at_end else p)
            got += c.length
            if got >= need:
                break
        out = np.vstack([pts[0]] + [p[1:] for p in pts[1:]])
        return out[::-1] if at_end else out

    margin = 1.5
    pa = moves(ia[0], ia[1], margin * da + 2.0 * tol, True)
    pb = moves(ib[0], ib[1], margin * db + 2.0 * tol, False)
    if skipped is not None:
        pm = moves(skipped[0], skipped[1], math.inf, False)
        return np.vstack([pa, pm[1:], pb[1:]])
    return np.vstack([pa, pb[1:]])


def _curvature_jump(a: Curve, b: Curve) -> float:
    ka = _frame(a, a.length)[2]
    kb = _frame(b, 0.0)[2]
    return float(np.linalg.norm(ka - kb))


def _jerk_peak(curve: Curve | None) -> float:
    """Peak |C_sss| (1/mm²) on a blend, from its samples; inf for no blend (a corner)."""
    if curve is None:
        return math.inf
    u = np.linspace(*curve.interval, DEV_SAMPLES)
    _, _, c3 = s_derivatives(curve.derivatives(u, 3))
    return float(np.max(np.linalg.norm(c3, axis=1)))


def _cluster(
    segments: list,
    items: list,
    k: int,
    blends: list,
    candidate: list[bool],
    joined: set[int],
    tol_of: Callable,
    skip: list[bool],
) -> Blend | None:
    """The blend from item k-1 to item k+1 over the short item k, where it beats the two blends
    at item k's ends (lower peak |C‴|), else None."""
    if skip[k - 1] or not (candidate[k - 1] and candidate[k]):
        return None
    ia, im, ib = items[k - 1], items[k], items[k + 1]
    if im[1] - im[0] + 1 > CLUSTER_MOVES or not (ia[1] in joined and im[1] in joined):
        return None
    tol = tol_of(segments[ia[1]])
    if tol_of(segments[im[1]]) != tol or im[2].length > CLUSTER_LENGTH * tol:
        return None
    ca, cb = ia[2], ib[2]
    if not (blendable(ca) and blendable(cb)):
        return None
    old = max(_jerk_peak(b.curve if b is not None else None) for b in (blends[k - 1], blends[k]))

    def programmed(da: float, db: float) -> np.ndarray:
        return _programmed_near(segments, ia, ib, da, db, tol, (im[0], im[1]))

    b = corner_blend(ca, cb, tol, SHARE * ca.length, SHARE * cb.length, None, programmed)
    if b is None or not _jerk_peak(b.curve) < CLUSTER_GAIN * old:
        return None
    return b


def smooth_segments(
    segments: list,
    stops: set[int],
    no_merge_after: set[int],
    mode: str,
    default_tolerance: float,
) -> Smoothed:
    """Smooth a program's segments (PathSegment) as ``mode`` says (module docstring).

    ``stops``: original indices after which motion stops (never blended, never merged across);
    ``no_merge_after``: indices after which an event sits (blended, but not merged across).
    """
    if mode not in SMOOTHING_MODES:
        raise GeometryError(f"unknown smoothing {mode!r} (known: {', '.join(SMOOTHING_MODES)})")
    n = len(segments)
    if mode == "off" or n == 0:
        return Smoothed(list(segments), list(range(n + 1)), list(range(n)))

    def tol_of(seg) -> float:
        t = seg.blend_tolerance
        return default_tolerance if t is None else float(t)

    # 1. group original segments into items: (first, last, curve, share of the tolerance used)
    group = compress_runs if mode == "compress" else merge_collinear
    items = group(segments, stops | no_merge_after, tol_of)
    out = Smoothed([], [0] * (n + 1), [0] * n)
    out.fitted_runs = sum(1 for g in items if g[1] > g[0] and getattr(g[2], "fitted", False))
    out.fitted_moves = sum(g[1] - g[0] + 1 for g in items if getattr(g[2], "fitted", False))
    out.merged_moves = sum(
        g[1] - g[0] + 1 for g in items if g[1] > g[0] and not getattr(g[2], "fitted", False)
    )
    # 2. a blend at each junction between items
    m = len(items)
    blends: list[Blend | None] = [None] * max(0, m - 1)
    candidate = [False] * max(0, m - 1)
    for k in range(m - 1):
        i_last = items[k][1]
        sa, sb = segments[i_last], segments[items[k + 1][0]]
        ca, cb = items[k][2], items[k + 1][2]
        if i_last in stops or not (_is_feed(sa) and _is_feed(sb) and _is_blend_mode(sa)):
            continue
        if not (blendable(ca) and blendable(cb)):
            continue
        ta, tb = ca.end_tangent(), cb.start_tangent()
        turn = math.acos(float(np.clip(np.dot(ta, tb), -1.0, 1.0)))
        if turn >= MAX_TURN:
            continue
        candidate[k] = True
        if turn < TANGENT_ANGLE and _curvature_jump(ca, cb) < CURVATURE_JUMP:
            continue
        ia, ib = items[k], items[k + 1]

        def used(da: float, db: float, ia=ia, ib=ib) -> float:
            return max(_used_near(ia, True, da), _used_near(ib, False, db))

        tol_k = tol_of(sa)

        def programmed(da: float, db: float, ia=ia, ib=ib, t=tol_k) -> np.ndarray:
            return _programmed_near(segments, ia, ib, da, db, t)

        direct = DIRECT_CHECK and (ia[3] > 0 or ib[3] > 0)
        blends[k] = corner_blend(
            ca, cb, tol_k, SHARE * ca.length, SHARE * cb.length, used,
            programmed if direct else None,
        )  # fmt: skip
    # 2b. corner clusters: a short item between two corners inside one G1 run is replaced, with
    # both blends, by one blend from the item before to the item after, where that one has the
    # lower peak |C‴| (the v³ jerk term that holds the feed at sharp corners)
    skip = [False] * m
    if CLUSTER_MOVES > 0 and m >= 3:
        max_move = MAX_RUN_MOVE if mode == "compress" else math.inf
        joined: set[int] = set()
        for r0, r1 in _runs(segments, stops | no_merge_after, tol_of, max_move):
            joined.update(range(r0, r1))  # junction j (moves j → j+1) lies inside a G1 run
        k = 1
        while k < m - 1:
            blend_k = _cluster(segments, items, k, blends, candidate, joined, tol_of, skip)
            if blend_k is not None:
                skip[k] = True
                blends[k - 1], blends[k] = blend_k, None
                out.clusters += 1
                k += 2  # the item after keeps its start for this blend
            else:
                k += 1
    # 3. the new segment list
    into: Blend | None = None  # the blend that ends at the next emitted item
    for k, (i0, i1, curve, _) in enumerate(items):
        seg = segments[i0]
        if skip[k]:  # replaced by the cluster blend emitted before it
            for i in range(i0, i1 + 1):
                out.start_of[i] = len(out.segments) - 1
                out.end_of[i] = len(out.segments) - 1
            continue
        s0 = into.trim_b if into is not None else 0.0
        after = blends[k] if k < m - 1 else None
        s1 = curve.length - (after.trim_a if after is not None else 0.0)
        first_new = len(out.segments)
        for i in range(i0, i1 + 1):
            out.start_of[i] = first_new
        if into is not None:
            out.start_of[i0] = first_new - 1  # the blend before it
        if s1 - s0 > 1e-9:
            piece = curve if (s0 == 0.0 and s1 == curve.length) else trim(curve, s0, s1)
            line = segments[i1].line if i1 > i0 else seg.line
            out.segments.append(
                replace(seg, curve=piece, line=line, blend_tolerance=segments[i1].blend_tolerance)
                if i1 > i0
                else replace(seg, curve=piece)
            )
        for i in range(i0, i1 + 1):
            out.end_of[i] = max(len(out.segments) - 1, 0)
        into = after
        if after is not None:
            j = k + 2 if k + 1 < m - 1 and skip[k + 1] else k + 1
            nxt = segments[items[j][0]]
            feed = min(segments[i1].feed, nxt.feed)
            if j == k + 2:
                feed = min(feed, segments[items[k + 1][0]].feed)
            out.segments.append(replace(segments[i1], curve=after.curve, feed=feed, line=nxt.line))
            out.blends += 1
    out.start_of[n] = len(out.segments)
    return out
