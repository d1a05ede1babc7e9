"""Stage two of TFSS: the jerk-limited method of eliminating interaction (JMEI, paper §4.2).

Input: a feed bound on a grid of arc length (the MTTP result). Corners are its local minima
(Algorithm 1 step 1). Severe overlaps (Eq. 26: the corners are too close for the jerk-limited
transition) are merged to the lower speed, re-evaluating backwards (Algorithm 1); the peak between
two corners is the grid maximum between them or, for slight overlaps, the highest reachable one
by bisection on Eq. 27 (Algorithm 2). Between corners a bell of at most seven phases (§4.1).

Beyond the paper: a bell may cross the bound between its corners (a curvature-limited plateau or a
bound rising more slowly than the bell); then the limiting point is added as a corner (both ends of
a flat stretch for a plateau) and the planning is repeated until no bell crosses. Spans whose
peak equals the higher corner speed cruise at the lower speed and make their transition at the
end nearer the higher corner, so they follow a monotone bound from below.

With numba, the scan merge's whole crossing loop runs in one compiled kernel (:func:`_loop_kernel`
on masks of the grid points; it calls the Python span limits as the Python loop does), and
each re-plan takes over the scan steps, peak bisections and slots of the spans that did not
change; the Python loop with the numpy references is the reference (the same float operations:
the same plan to the bit, see tests/planning/test_jmei_compiled.py).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.signal import peak_prominences

from cnc_emu.planning import jit
from cnc_emu.planning.profile import FeedProfile, constant_jerk_state
from cnc_emu.planning.scurve import (
    Pieces,
    bell_pieces,
    integrate_pieces,
    reachable_peak,
    reachable_speed,
    transition_distance,
    transition_distance_1,
    transition_pieces,
)

CROSS_TOL = 5e-5  # relative tolerance of the bound-crossing test (v; numerical noise level)
MAX_CROSS_ITER = 40
RUN_CORNERS = 8  # limiting points added per long crossing run and iteration
STRIDE_AFTER = 3  # iterations with one limiting point per run before adding several
CORNER_PROMINENCE = 2e-3  # share of the top feed a minimum must stand out by to be a corner
PASSED_SHARE = 0.6  # a corner the scan lowers below this share of its bound is passed (see
# :func:`passed_corners`)
V_EPS = 1e-3  # [mm/s] below this a span does not cruise (it would take forever)
RELAX_MIN_CORNERS = 2  # a staircase of at least this many spans is tried as one gentler bell
RELAX_LEVELS = 12  # the gentler bells' jerk: the span's J halved up to this many times
RELAX_STEP = 0.125  # ... found to this share of a halving (bisection)
RELAX_GROUPS = 6  # staircases tried per call, those with the most time to gain first
RELAX_MIN_GAIN = 0.01  # ... if a bell could save this share of their time
RELAX_TRIMS = (0, 1, 2, 3, 5, 8)  # steps kept at each end of a staircase (its first steps sit
# where the bound is flattest: a bell from the corner itself crosses there)
ROOM_TRIALS = 14  # axis_room's span limits: all of A_t's room, then 13 golden-section steps
GOLDEN = 0.6180339887498949  # (√5 − 1)/2
ROOM_LOW = 0.5  # ... searched down to this share of the room


# (corner grid indices, the bound) -> the tangential (A, J) of each span between the corners
SpanLimits = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, slots=True)
class JmeiResult:
    """The stage-two profile and its bookkeeping."""

    profile: FeedProfile
    corners: int  # corners found in the bound (local minima, ends included)
    corners_merged: int  # corners whose speed Algorithm 1 lowered
    corners_added: int  # limiting points added where a bell crossed the bound
    corner_s: np.ndarray  # [mm] final corner positions
    corner_v: np.ndarray  # [mm/s] final corner speeds
    corner_piece: np.ndarray  # index of the profile piece boundary at each corner
    found_s: np.ndarray  # [mm] positions of the corners found in the bound
    merged_s: np.ndarray  # [mm] positions of the corners Algorithm 1 (or the scan) lowered


def find_corners(v: np.ndarray, prominence: float = 0.0) -> np.ndarray:
    """Indices of local minima of ``v`` (both ends of a flat minimum), the ends included.

    ``prominence`` (mm/s): a minimum counts only if the feed rises by at least this much on both
    sides before it comes back below it (removes numerical ripples, e.g. of an RBF solution).
    """
    n = len(v)
    if n <= 2:
        return np.arange(n)
    # collapse runs of equal values
    change = np.concatenate(([True], v[1:] != v[:-1]))
    starts = np.flatnonzero(change)
    ends = np.concatenate((starts[1:] - 1, [n - 1]))
    rv = v[starts]
    m = len(rv)
    is_min = np.zeros(m, dtype=bool)
    if m >= 3:
        is_min[1:-1] = (rv[:-2] > rv[1:-1]) & (rv[2:] > rv[1:-1])
    out = [0, n - 1]
    mins = np.flatnonzero(is_min)
    if prominence > 0.0 and len(mins):
        prom = peak_prominences(-rv, mins)[0]
        mins = mins[prom >= prominence]
    for r in mins:
        out.append(int(starts[r]))
        out.append(int(ends[r]))
    return np.unique(np.asarray(out, dtype=int))


def _per_pair(x, n: int) -> np.ndarray:
    """Scalar or per-span limit as an array of ``n`` floats (``x`` itself when it is one
    already: the callers do not write to it)."""
    if isinstance(x, np.ndarray) and x.shape == (n,) and x.dtype == np.float64:
        return x
    return np.broadcast_to(np.asarray(x, dtype=float), (n,)).astype(float)


def merge_severe(
    vc: np.ndarray,
    dist: np.ndarray,
    am: float | np.ndarray,
    jm: float | np.ndarray,
    fixed: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1: where D_min(j, j+1) > P(j, j+1) (Eq. 26) both corners take the minimum speed;
    then the earlier pairs are re-evaluated. A corner flagged ``fixed`` (the committed start of a
    window) keeps its speed; a pair whose higher corner is fixed is left alone (the window guard
    distance makes that case unreachable). ``am``, ``jm``: tangential limits, one per pair or
    scalars."""
    v = vc.astype(float).copy()
    n = max(len(v) - 1, 0)
    am_l = _per_pair(am, n).tolist()
    jm_l = _per_pair(jm, n).tolist()
    lowered = np.zeros(len(v), dtype=bool)
    j = 0
    guard = 0
    while j < len(v) - 1:
        guard += 1
        if guard > 50 * len(v) + 100:
            break
        d = transition_distance_1(v[j], v[j + 1], am_l[j], jm_l[j])
        if d > dist[j] * (1.0 + 1e-12):
            lo_idx = j if v[j] < v[j + 1] else j + 1
            hi_idx = j + 1 if lo_idx == j else j
            if fixed[hi_idx]:
                j += 1
                continue
            v[hi_idx] = v[lo_idx]
            lowered[hi_idx] = True
            if hi_idx == j and j > 0:
                j -= 1
                continue
        j += 1
    return v, lowered


def scan_reachable(
    vc: np.ndarray, dist: np.ndarray, am: float | np.ndarray, jm: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bidirectional scan: forward and backward, cap each corner at the speed reachable from its
    neighbour with a jerk-limited transition (Klipper-style look-ahead on corner speeds).
    ``am``, ``jm``: tangential limits, one per pair of neighbours or scalars. Compiled with
    numba when it is installed (the same float operations as the Python loops)."""
    v = vc.astype(float).copy()
    before = v.copy()
    n = max(len(v) - 1, 0)
    if jit.HAVE_NUMBA and n > 0:
        d = np.ascontiguousarray(dist, dtype=float)
        v = _fused("_scan_kernel")(v, d, _per_pair(am, n), _per_pair(jm, n))
        return v, v < before
    am_l = _per_pair(am, n).tolist()
    jm_l = _per_pair(jm, n).tolist()
    d_l = np.asarray(dist, dtype=float).tolist()
    vl = v.tolist()
    for k in range(n):  # forward: can we accelerate from k to k+1?
        if vl[k + 1] > vl[k] and transition_distance_1(vl[k], vl[k + 1], am_l[k], jm_l[k]) > d_l[k]:
            vl[k + 1] = _reachable(vl[k], d_l[k], am_l[k], jm_l[k])
    for k in range(n, 0, -1):  # backward: can we decelerate from k-1 to k?
        a_, j_, d_ = am_l[k - 1], jm_l[k - 1], d_l[k - 1]
        if vl[k - 1] > vl[k] and transition_distance_1(vl[k], vl[k - 1], a_, j_) > d_:
            vl[k - 1] = _reachable(vl[k], d_, a_, j_)
    v = np.asarray(vl, dtype=float)
    return v, v < before


def _tdist(va, vb, a, j, r):  # numba helper: transition_distance(va, vb) with r = a²/j
    dv = abs(vb - va)
    if dv > r:
        return 0.5 * (va + vb) * (a / j + dv / max(a, 1e-300))
    return (va + vb) * np.sqrt(dv / j)


def _scan_kernel(v, dist, am, jm):  # numba kernel of scan_reachable (plain loops)
    n = v.shape[0] - 1
    for step in range(2 * n):
        if step < n:  # forward: can we accelerate from k to k+1?
            k, lo_i, hi_i = step, step, step + 1
        else:  # backward: can we decelerate from k-1 to k?
            k = 2 * n - step - 1
            lo_i, hi_i = k + 1, k
        v[hi_i] = _nb_scan_step(v[lo_i], v[hi_i], am[k], jm[k], dist[k])
    return v


def _scan_step(v0, v1, a_, j_, d_):
    # one step of _scan_kernel: the speed v1 of the neighbour after the step from v0
    if not v1 > v0:
        return v1
    dv = abs(v1 - v0)
    if dv > a_ * a_ / j_:
        need = 0.5 * (v0 + v1) * (a_ / j_ + dv / a_)
    else:
        need = (v0 + v1) * math.sqrt(dv / j_)
    if not need > d_:
        return v1
    # reachable_speed(v0, d_, a_, j_)
    if d_ <= 0.0:
        return v0
    p = 2.0 * v0 / j_
    q = -d_ / j_
    disc = math.sqrt(q * q / 4.0 + p**3.0 / 27.0)  # pow, as in Python
    x = math.copysign(abs(-q / 2 + disc) ** (1 / 3), -q / 2 + disc)
    x += math.copysign(abs(-q / 2 - disc) ** (1 / 3), -q / 2 - disc)
    x = max(x, 0.0)
    for _ in range(3):
        f = j_ * x**3.0 + 2.0 * v0 * x - d_
        x -= f / (3.0 * j_ * x * x + 2.0 * v0 + 1e-300)
    vr = v0 + j_ * x * x
    if vr - v0 > a_ * a_ / j_:
        b = a_ * a_ / j_
        c = -(v0 * v0) + v0 * b - 2.0 * d_ * a_
        vr = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return vr


def _reachable(v0: float, dist: float, am: float, jm: float) -> float:
    """Highest speed reachable from v0 (a = 0 at both ends) within ``dist``."""
    return reachable_speed(float(v0), float(dist), am, jm)


def span_pieces(
    v1: float, v2: float, vp: float, dist: float, am: float, jm: float, low_cruise: bool = False
) -> Pieces:
    """The bell of one span; with no peak above the higher corner, one transition and a cruise
    at the higher speed (at the lower one where ``low_cruise``: the staircase's spans)."""
    if dist <= 0.0:
        return Pieces(np.zeros(0), np.zeros(0))
    if vp > max(v1, v2) * (1.0 + 1e-12) + 1e-12:
        return bell_pieces(v1, v2, vp, dist, am, jm)
    tr = transition_pieces(v1, v2, am, jm)
    d_tr = float(transition_distance(v1, v2, am, jm))
    at = min(v1, v2) if low_cruise else max(v1, v2)
    cruise = dist - d_tr
    if cruise <= 0.0 or at <= V_EPS:
        if at <= V_EPS and cruise > 1e-12 * max(dist, 1.0):
            # cannot cruise at rest: use a bell with a tiny peak instead
            vp2 = float(reachable_peak(v1, v2, dist, max(v1, v2) * 4 + 1.0, am, jm))
            return bell_pieces(v1, v2, vp2, dist, am, jm)
        return tr
    c = Pieces(np.array([cruise / at]), np.zeros(1))
    if (v1 < v2) == low_cruise:
        return Pieces(np.concatenate((c.dt, tr.dt)), np.concatenate((c.j, tr.j)))
    return Pieces(np.concatenate((tr.dt, c.dt)), np.concatenate((tr.j, c.j)))


def _transition_slots(va: np.ndarray, vb: np.ndarray, am: np.ndarray, jm: np.ndarray):
    """(dt, j) of the transitions va → vb as three slots each (jerk +J, 0, −J; zero-length slots
    where a transition has two substages or none), shape (n, 3); ``am``, ``jm`` per transition."""
    dv = vb - va
    sgn = np.where(dv >= 0.0, 1.0, -1.0)
    adv = np.abs(dv)
    three = adv > am * am / jm
    tj = np.where(three, am / jm, np.sqrt(adv / jm))
    ta = np.where(three, np.maximum(adv / am - am / jm, 0.0), 0.0)
    tj = np.where(adv > 0.0, tj, 0.0)
    dt = np.column_stack((tj, ta, tj))
    jj = (sgn * jm)[:, None] * np.array([1.0, 0.0, -1.0])[None, :]
    return dt, jj


def build_profile(
    s_c: np.ndarray,
    v_c: np.ndarray,
    peaks: np.ndarray,
    am: float | np.ndarray,
    jm: float | np.ndarray,
    low_cruise: np.ndarray | None = None,
) -> tuple[FeedProfile, np.ndarray]:
    """Concatenate the span bells into one FeedProfile (global s, t from 0).

    Also returns, for each corner, the index of the piece boundary where the profile reaches it.
    Every span is laid out in nine slots (cruise before, up to the peak, cruise at the peak,
    down, cruise after; :func:`span_pieces` says which are used) and integrated from its
    corner state slot by slot for all spans at once. ``am``, ``jm``: the tangential limits, one
    per span or scalars. A span with no peak above its higher corner makes its one transition
    and cruises at the higher speed, or at the lower one where ``low_cruise`` (per span; the
    staircase's spans, whose safety under the bound rests on it).
    """
    prof, anchors, _, _ = _build_spans(s_c, v_c, peaks, am, jm, low_cruise)
    return prof, anchors


def _build_spans(
    s_c: np.ndarray,
    v_c: np.ndarray,
    peaks: np.ndarray,
    am: float | np.ndarray,
    jm: float | np.ndarray,
    low_cruise: np.ndarray | None = None,
    span_floor: np.ndarray | None = None,
) -> tuple[FeedProfile, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`build_profile`, and also each span's nine slots (dt, j and the start states s, v,
    a; one row per span, which fixes its pieces) and the piece durations. ``span_floor``: the
    smallest bound over each span (its corners' grid points included), which caps the tiny peak
    of a span that cannot cruise at rest (:func:`_tiny_cap`)."""
    s_c = np.asarray(s_c, dtype=float)
    v_c = np.asarray(v_c, dtype=float)
    n = len(s_c) - 1
    am = _per_pair(am, n)
    jm = _per_pair(jm, n)
    if jit.HAVE_NUMBA and n > 0:
        dt, jj, s0, v0, a0 = _spans_compiled(s_c, v_c, peaks, am, jm, low_cruise, span_floor)
        keep = dt > 0.0  # the kernel zeroes the slots of at most 1e-11 s
        return _flatten_spans(s_c, v_c, dt, jj, s0, v0, a0, keep)
    v1, v2 = v_c[:-1], v_c[1:]
    vp = np.asarray(peaks, dtype=float).copy()
    dist = np.diff(s_c)
    hi = np.maximum(v1, v2)
    low = np.minimum(v1, v2)
    bell = vp > hi * (1.0 + 1e-12) + 1e-12
    lowc = np.zeros(n, dtype=bool) if low_cruise is None else np.asarray(low_cruise, dtype=bool)
    at = np.where(lowc, low, hi)  # the plain spans' cruise speed
    d_tr = transition_distance(v1, v2, am, jm)
    cruise = dist - d_tr
    no_cruise = ~bell & ((cruise <= 0.0) | (at <= V_EPS))
    # cannot cruise at rest: a bell with a tiny peak instead
    tiny = no_cruise & (at <= V_EPS) & (cruise > 1e-12 * np.maximum(dist, 1.0))
    if np.any(tiny):
        floor = None if span_floor is None else np.asarray(span_floor, dtype=float)[tiny]
        vp[tiny] = _reachable_peaks(
            v1[tiny], v2[tiny], dist[tiny], _tiny_cap(hi[tiny], floor), am[tiny], jm[tiny]
        )
        bell = bell | tiny
    plain = ~bell & ~no_cruise  # one transition and a cruise (at `at`)
    dt = np.zeros((n, 9))
    jj = np.zeros((n, 9))
    # slots 1–3: up to the peak (bell) or the one transition v1 → v2
    up_to = np.where(bell, vp, v2)
    dt[:, 1:4], jj[:, 1:4] = _transition_slots(v1, up_to, am, jm)
    # slots 5–7: down from the peak (bells only)
    d_dt, d_j = _transition_slots(vp, v2, am, jm)
    dt[:, 5:8] = np.where(bell[:, None], d_dt, 0.0)
    jj[:, 5:8] = np.where(bell[:, None], d_j, 0.0)
    d_bell = transition_distance(v1, vp, am, jm) + transition_distance(vp, v2, am, jm)
    mid = dist - d_bell
    with np.errstate(divide="ignore", invalid="ignore"):
        dt[:, 4] = np.where(bell & (mid > 0.0) & (vp > 0.0), mid / np.maximum(vp, 1e-300), 0.0)
        t_cr = np.where(plain, cruise / np.maximum(at, 1e-300), 0.0)
    # cruise before the transition (slot 0, at v1) when v1 is the cruise speed, after it
    # (slot 4, at v2, with no bell there) otherwise
    first = (v1 < v2) == lowc
    dt[:, 0] = np.where(first, t_cr, 0.0)
    dt[:, 4] = dt[:, 4] + np.where(first, 0.0, t_cr)
    dt[dist <= 0.0] = 0.0
    keep = dt > 1e-11
    dt = np.where(keep, dt, 0.0)
    # integrate all spans slot by slot from their corner state (s, v, a = 0)
    S, V, A = s_c[:-1].copy(), v1.copy(), np.zeros(n)
    s0, v0, a0 = np.empty((n, 9)), np.empty((n, 9)), np.empty((n, 9))
    for k in range(9):
        h, j = dt[:, k], jj[:, k]
        s0[:, k], v0[:, k], a0[:, k] = S, V, A
        S = S + h * (V + h * (A / 2.0 + h * j / 6.0))
        V = V + h * (A + h * j / 2.0)
        A = A + h * j
    return _flatten_spans(s_c, v_c, dt, jj, s0, v0, a0, keep)


def _flatten_spans(s_c, v_c, dt, jj, s0, v0, a0, keep):
    """The profile of the spans' used slots (:func:`_build_spans`' second half)."""
    counts = np.sum(keep, axis=1)
    anchors = np.concatenate(([0], np.cumsum(counts))).astype(int)
    flat = keep.ravel()
    d = dt.ravel()[flat]
    s = np.concatenate((s0.ravel()[flat], s_c[-1:]))
    v = np.concatenate((v0.ravel()[flat], v_c[-1:]))
    a = a0.ravel()[flat]
    # snap the corner states (a = 0 at corners by construction)
    ok = anchors <= len(d)
    s[anchors[ok]] = s_c[ok]
    v[anchors[ok]] = v_c[ok]
    t = np.concatenate(([0.0], np.cumsum(d)))
    prof = FeedProfile(t=t, s=s, v=np.maximum(v, 0.0), a=a, j=jj.ravel()[flat])
    return prof, anchors, np.hstack((dt, jj, s0, v0, a0)), d


def _tiny_cap(hi: np.ndarray, floor: np.ndarray | None) -> np.ndarray:
    """The highest peak of a span that cannot cruise at rest (its lower speed ~0): 4× its higher
    corner + 1 mm/s, at most the smallest bound over the span where it is known, but not below
    the higher corner (then the span cruises there). Without the bound's cap a staircase span
    from a corner to a stop rose to 3× a slow arc's feed."""
    cap = hi * 4 + 1.0
    if floor is None:
        return cap
    return np.minimum(cap, np.maximum(floor, hi))


def _spans_compiled(s_c, v_c, peaks, am, jm, low_cruise, span_floor=None):
    """The nine slots of every span (dt, j, start s, v, a) by the numba kernel: the same float
    operations as the numpy code of :func:`_build_spans` (its reference)."""
    n = len(s_c) - 1
    lowc = np.zeros(n, dtype=np.bool_) if low_cruise is None else np.asarray(low_cruise, bool)
    lowc = np.ascontiguousarray(lowc)
    vp = np.array(peaks, dtype=float)
    force = np.zeros(n, dtype=np.bool_)
    args = (np.ascontiguousarray(s_c), np.ascontiguousarray(v_c), am, jm, lowc)
    out = _fused("_spans_kernel")(*args, vp, force)
    tiny = out[5]
    if np.any(tiny):
        # cannot cruise at rest: a bell with a tiny peak instead (as the numpy code)
        v1, v2 = v_c[:-1][tiny], v_c[1:][tiny]
        dist = np.diff(s_c)[tiny]
        hi = np.maximum(v1, v2)
        floor = None if span_floor is None else np.asarray(span_floor, dtype=float)[tiny]
        vp[tiny] = _reachable_peaks(v1, v2, dist, _tiny_cap(hi, floor), am[tiny], jm[tiny])
        out = _fused("_spans_kernel")(*args, vp, tiny)
    return out[:5]


def _span_slots(i, s_c, v_c, am, jm, lowc, vp, force, dt, jj, s0, v0, a0):
    # span i of _spans_kernel (its rows of dt and jj are zero on entry): the slots and
    # their start states; returns whether it is a span from rest that needs a tiny peak
    tiny = False
    v1, v2, a_, j_ = v_c[i], v_c[i + 1], am[i], jm[i]
    dist = s_c[i + 1] - s_c[i]
    hi = max(v1, v2)
    low = min(v1, v2)
    bell = force[i] or vp[i] > hi * (1.0 + 1e-12) + 1e-12
    at = low if lowc[i] else hi
    r = a_ * a_ / j_
    d_tr = _nb_tdist(v1, v2, a_, j_, r)
    cruise = dist - d_tr
    no_cruise = (not bell) and (cruise <= 0.0 or at <= V_EPS)
    if no_cruise and at <= V_EPS and cruise > 1e-12 * max(dist, 1.0):
        tiny = True
    plain = (not bell) and (not no_cruise)
    p = vp[i]
    # slots 1-3: up to the peak (bell) or the one transition v1 -> v2; 5-7 down (bells)
    for half in range(2):
        if half == 0:
            va, vb, base = v1, (p if bell else v2), 1
        else:
            if not bell:
                continue
            va, vb, base = p, v2, 5
        d = vb - va
        sg = 1.0 if d >= 0.0 else -1.0
        ad = abs(d)
        if ad > r:
            tj = a_ / j_
            ta = max(ad / a_ - a_ / j_, 0.0)
        else:
            tj = np.sqrt(ad / j_)
            ta = 0.0
        if not ad > 0.0:
            tj = 0.0
        sj = sg * j_
        dt[i, base], dt[i, base + 1], dt[i, base + 2] = tj, ta, tj
        jj[i, base], jj[i, base + 1], jj[i, base + 2] = sj * 1.0, sj * 0.0, sj * -1.0
    # the bell's distance: transition_distance(v1, vp) + transition_distance(vp, v2)
    mid = dist - (_nb_tdist(v1, p, a_, j_, r) + _nb_tdist(p, v2, a_, j_, r))
    slot4 = mid / max(p, 1e-300) if (bell and mid > 0.0 and p > 0.0) else 0.0
    t_cr = cruise / max(at, 1e-300) if plain else 0.0
    first = (v1 < v2) == lowc[i]
    dt[i, 0] = t_cr if first else 0.0
    dt[i, 4] = slot4 + (0.0 if first else t_cr)
    if dist <= 0.0:
        for k in range(9):
            dt[i, k] = 0.0
    for k in range(9):
        if not dt[i, k] > 1e-11:
            dt[i, k] = 0.0
    # integrate the span slot by slot from its corner state (s, v, a = 0)
    S, V, A = s_c[i], v1, 0.0
    for k in range(9):
        h, jk = dt[i, k], jj[i, k]
        s0[i, k], v0[i, k], a0[i, k] = S, V, A
        S = S + h * (V + h * (A / 2.0 + h * jk / 6.0))
        V = V + h * (A + h * jk / 2.0)
        A = A + h * jk
    return tiny


def _spans_kernel(s_c, v_c, am, jm, lowc, vp, force):  # numba kernel of _build_spans' slots
    n = s_c.shape[0] - 1
    dt = np.zeros((n, 9))
    jj = np.zeros((n, 9))
    s0 = np.empty((n, 9))
    v0 = np.empty((n, 9))
    a0 = np.empty((n, 9))
    tiny = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        tiny[i] = _nb_span_slots(i, s_c, v_c, am, jm, lowc, vp, force, dt, jj, s0, v0, a0)
    return dt, jj, s0, v0, a0, tiny


def build_profile_reference(
    s_c: np.ndarray,
    v_c: np.ndarray,
    peaks: np.ndarray,
    am: float,
    jm: float,
    low_cruise: np.ndarray | None = None,
) -> tuple[FeedProfile, np.ndarray]:
    """:func:`build_profile` span by span with :func:`span_pieces` (the reference of the
    vectorized version, kept for the tests)."""
    dts, js = [], []
    anchors = [0]  # piece boundary at each corner, to snap s exactly
    count = 0
    for k in range(len(s_c) - 1):
        low = bool(low_cruise[k]) if low_cruise is not None else False
        d = float(s_c[k + 1] - s_c[k])
        p = span_pieces(float(v_c[k]), float(v_c[k + 1]), float(peaks[k]), d, am, jm, low)
        keep = p.dt > 1e-11
        dts.append(p.dt[keep])
        js.append(p.j[keep])
        count += int(np.sum(keep))
        anchors.append(count)
    dt = np.concatenate(dts) if dts else np.zeros(0)
    j = np.concatenate(js) if js else np.zeros(0)
    s, v, a = integrate_pieces(float(s_c[0]), float(v_c[0]), 0.0, dt, j)
    # snap the corner states (removes round-off drift; a = 0 at corners by construction)
    for k, idx in enumerate(anchors):
        if 0 < idx <= len(dt):
            s[idx] = s_c[k]
            v[idx] = v_c[k]
    t = np.concatenate(([0.0], np.cumsum(dt)))
    prof = FeedProfile(t=t, s=s, v=np.maximum(v, 0.0), a=a[:-1], j=j)
    return prof, np.asarray(anchors, dtype=int)


def probe_profile(
    prof: FeedProfile,
    gs: np.ndarray,
    per_interval: int = 3,
    min_per_piece: int = 4,
    *,
    dt: np.ndarray | None = None,
    pieces: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(s, v, a, j) at sample times chosen so that every grid interval a piece covers gets about
    ``per_interval`` samples (and every piece at least ``min_per_piece``): O(grid + pieces).

    ``dt``: the piece durations (default the differences of ``prof.t``); ``pieces``: probe only
    these pieces (sorted indices; then the profile's end point is not added)."""
    sel = np.arange(prof.pieces) if pieces is None else np.asarray(pieces, dtype=int)
    first = np.searchsorted(gs, prof.s[sel], side="left")
    last = np.searchsorted(gs, prof.s[sel + 1], side="right")
    counts = np.clip(per_interval * (last - first + 1), min_per_piece, 100000)
    if jit.HAVE_NUMBA and len(sel):
        h = (prof.t[sel + 1] - prof.t[sel]) if dt is None else dt[sel]
        s, v, a, jj = _fused("_probe_kernel")(prof.s, prof.v, prof.a, prof.j, sel, counts, h)
    else:
        k = np.repeat(sel, counts)
        starts = np.cumsum(counts) - counts
        frac = (np.arange(int(np.sum(counts))) - np.repeat(starts, counts)) / np.repeat(
            counts, counts
        )
        tau = frac * ((prof.t[k + 1] - prof.t[k]) if dt is None else dt[k])
        v0, a0, jj = prof.v[k], prof.a[k], prof.j[k]
        s, v, a = constant_jerk_state(prof.s[k], v0, a0, jj, tau)
    if pieces is not None:
        return s, v, a, jj
    s = np.concatenate((s, prof.s[-1:]))
    v = np.concatenate((v, prof.v[-1:]))
    a = np.concatenate((a, a[-1:] if len(a) else np.zeros(1)))
    jj = np.concatenate((jj, jj[-1:] if len(jj) else np.zeros(1)))
    return s, v, a, jj


def _probe_kernel(ps, pv, pa, pj, sel, counts, h):  # numba kernel of probe_profile's samples
    total = 0
    for q in range(sel.shape[0]):
        total += counts[q]
    s = np.empty(total)
    v = np.empty(total)
    a = np.empty(total)
    j = np.empty(total)
    i = 0
    for q in range(sel.shape[0]):
        k, c, hk = sel[q], counts[q], h[q]
        s0, v0, a0, j0 = ps[k], pv[k], pa[k], pj[k]
        for m in range(c):
            tau = (m / c) * hk
            # constant_jerk_state(s0, v0, a0, j0, tau)
            s[i] = s0 + tau * (v0 + tau * (a0 / 2.0 + tau * j0 / 6.0))
            v[i] = v0 + tau * (a0 + tau * j0 / 2.0)
            a[i] = a0 + tau * j0
            j[i] = j0
            i += 1
    return s, v, a, j


def velocity_at_s(
    prof: FeedProfile, s_query: np.ndarray, dt: np.ndarray | None = None
) -> np.ndarray:
    """Feed where the profile passes the arc lengths ``s_query`` (cubic inverted per piece).

    Safeguarded Newton per point; compiled with numba when it is installed (the same float
    operations as the numpy fallback, so the same result). ``dt``: the piece durations (default
    the differences of ``prof.t``)."""
    n = prof.pieces
    sq = np.clip(np.asarray(s_query, dtype=float), prof.s[0], prof.s[-1])
    k = np.clip(np.searchsorted(prof.s, sq, side="right") - 1, 0, n - 1)
    h = prof.t[k + 1] - prof.t[k] if dt is None else dt[k]
    s0, v0, a0, jj = prof.s[k], prof.v[k], prof.a[k], prof.j[k]
    if jit.HAVE_NUMBA:
        return _fused("_invert_pieces")(sq, h, s0, v0, a0, jj)
    return _invert_pieces_numpy(sq, h, s0, v0, a0, jj)


def _reachable_peaks(
    v1: np.ndarray,
    v2: np.ndarray,
    dist: np.ndarray,
    vmax: np.ndarray,
    am: float | np.ndarray,
    jm: float | np.ndarray,
) -> np.ndarray:
    """:func:`~cnc_emu.planning.scurve.reachable_peak` for many spans: the numba kernel (the
    same bisection and float operations, so the same result) or the numpy reference."""
    n = len(v1)
    if not jit.HAVE_NUMBA:
        return reachable_peak(v1, v2, dist, vmax, am, jm)
    args = (v1, v2, dist, vmax, _per_pair(am, n), _per_pair(jm, n))
    return _fused("_peak_kernel")(*(np.ascontiguousarray(x, dtype=float) for x in args))


def _peak_kernel(v1, v2, dist, vmax, am, jm):  # numba kernel of reachable_peak
    n = v1.shape[0]
    lo = np.maximum(v1, v2)
    hi = np.maximum(vmax, lo)
    a = lo.copy()
    b = hi.copy()
    eps4 = 4.0 * 2.220446049250313e-16
    out = np.empty(n)
    for it in range(65):
        conv = True
        for i in range(n):
            # the bell's distance at the trial peak vp: transition_distance(v1, vp) +
            # transition_distance(vp, v2), as in scurve (Eq. 26 / 27)
            vp = hi[i] if it == 0 else 0.5 * (a[i] + b[i])
            ai, ji, x1, x2 = am[i], jm[i], v1[i], v2[i]
            r = ai * ai / ji
            fits = _nb_tdist(x1, vp, ai, ji, r) + _nb_tdist(vp, x2, ai, ji, r) <= dist[i]
            if it == 0:
                out[i] = 1.0 if fits else 0.0  # does the highest peak fit?
                continue
            if fits:
                a[i] = vp
            else:
                b[i] = vp
            if not (b[i] - a[i] <= eps4 * b[i]):
                conv = False
        if it > 0 and conv:
            break
    for i in range(n):
        out[i] = hi[i] if out[i] > 0.5 else a[i]
    return out


def _invert_pieces(sq, h, s0, v0, a0, jj):  # numba kernel of velocity_at_s (plain loops)
    m = sq.shape[0]
    out = np.empty(m)
    eps2 = 2.0 * 2.220446049250313e-16
    for i in range(m):
        hi_ = h[i]
        sv, vv, av, jv, target = s0[i], v0[i], a0[i], jj[i], sq[i]
        if vv > 1e-9:
            t = (target - sv) / max(vv, 1e-12)
            t = min(max(t, 0.0), hi_)
        else:
            t = 0.5 * hi_
        lo = 0.0
        up = hi_
        tol = eps2 * max(abs(target), 1.0)
        step_tol = 1e-14 * max(hi_, 1e-300)
        for _ in range(60):
            f = sv + t * (vv + t * (av / 2.0 + t * jv / 6.0)) - target
            if f < 0:
                lo = t
            if f > 0:
                up = t
            d = vv + t * (av + t * jv / 2.0)
            nt = t - f / max(d, 1e-300)
            if nt <= lo or nt >= up or d <= 1e-12:
                nt = 0.5 * (lo + up)
            hit = abs(f) <= tol
            if hit:
                nt = t
            done = hit or abs(nt - t) <= step_tol
            t = nt
            if done:
                break
        out[i] = vv + t * (av + t * jv / 2.0)
    return out


def _invert_pieces_numpy(sq, h, s0, v0, a0, jj):
    lo = np.zeros_like(sq)
    hi = h.copy()
    tau = np.where(v0 > 1e-9, np.clip((sq - s0) / np.maximum(v0, 1e-12), 0.0, h), 0.5 * h)
    todo = np.arange(len(sq))  # safeguarded Newton on the points not converged yet
    for _ in range(60):
        t_, s0_, v0_, a0_, j_ = tau[todo], s0[todo], v0[todo], a0[todo], jj[todo]
        f = s0_ + t_ * (v0_ + t_ * (a0_ / 2.0 + t_ * j_ / 6.0)) - sq[todo]
        lo_ = np.where(f < 0, t_, lo[todo])
        hi_ = np.where(f > 0, t_, hi[todo])
        d = v0_ + t_ * (a0_ + t_ * j_ / 2.0)
        nt = t_ - f / np.maximum(d, 1e-300)
        nt = np.where((nt <= lo_) | (nt >= hi_) | (d <= 1e-12), 0.5 * (lo_ + hi_), nt)
        hit = np.abs(f) <= 2.0 * np.finfo(float).eps * np.maximum(np.abs(sq[todo]), 1.0)
        nt = np.where(hit, t_, nt)  # already at the root (to round-off): keep it
        done = hit | (np.abs(nt - t_) <= 1e-14 * np.maximum(h[todo], 1e-300))
        tau[todo], lo[todo], hi[todo] = nt, lo_, hi_
        todo = todo[~done]
        if len(todo) == 0:
            break
    return constant_jerk_state(s0, v0, a0, jj, tau)[1]


def _crossings(
    prof: FeedProfile,
    gs: np.ndarray,
    gv: np.ndarray,
    dt: np.ndarray | None = None,
    pieces: np.ndarray | None = None,
    points: np.ndarray | None = None,
) -> list[tuple[float, float, float, float]]:
    """Runs where the feed exceeds the bound: (s of the worst ratio, ratio, s_first, s_last).

    ``pieces``, ``points``: test only these pieces and grid points (those of whole spans between
    corners: a corner is never above the bound, so no run reaches past one); ``dt`` the piece
    durations."""
    if prof.pieces == 0:
        return []
    s, v, _, _ = probe_profile(prof, gs, per_interval=3, min_per_piece=6, dt=dt, pieces=pieces)
    # the bound is concave between grid points, so accelerating bells touch it at grid points:
    # test those exactly too
    gq = gs if points is None else gs[points]
    s = np.concatenate((s, gq))
    v = np.concatenate((v, velocity_at_s(prof, gq, dt)))
    order = np.argsort(s, kind="stable")
    s, v = s[order], v[order]
    b2 = np.interp(s, gs, gv * gv)
    over = v * v > b2 * (1.0 + 2 * CROSS_TOL) + 1e-12
    if not np.any(over):
        return []
    out = []
    idx = np.flatnonzero(over)
    breaks = np.flatnonzero(np.diff(idx) > 1)
    run_starts = np.concatenate(([0], breaks + 1))
    run_ends = np.concatenate((breaks, [len(idx) - 1]))
    for a, b in zip(run_starts, run_ends):
        sel = idx[a : b + 1]
        ratio = v[sel] / np.sqrt(np.maximum(b2[sel], 1e-300))
        k = int(np.argmax(ratio))
        out.append((float(s[sel[k]]), float(ratio[k]), float(s[sel[0]]), float(s[sel[-1]])))
    return out


def jmei(
    gs: np.ndarray,
    gv: np.ndarray,
    am: float,
    jm: float,
    *,
    v_start: float | None = None,
    merge: str = "paper",
    extra_corners: np.ndarray | None = None,
    span_limits: SpanLimits | None = None,
    pass_dips: bool = False,
) -> JmeiResult:
    """Re-plan the bound ``gv`` (feed at grid arc lengths ``gs``) with jerk-limited bells.

    ``v_start``: the committed feed at gs[0] (fixed; default the bound there). ``merge``:
    "paper" (Algorithm 1: both corners take the minimum) or "scan" (bidirectional scan: only the
    higher corner is lowered, to the speed reachable from the lower one). ``span_limits``: maps
    the sorted corner grid indices to the tangential (A, J) of each span between them (exact
    axis-wise room, see :func:`cnc_emu.planning.pipeline.axis_room`); default ``am``, ``jm``
    everywhere. ``pass_dips`` (merge "scan"): the minima of the bound the scan lowers far below
    it are passed, not corners (:func:`passed_corners`; TFSS's stage two: SCD keeps a corner at
    every minimum, as sharp-corner detection does). With numba and merge "scan" the crossing
    loop runs compiled (:func:`_loop_kernel`). TFSS's pipeline then replaces staircases by gentle
    bells where that is faster (:func:`relax_staircases`).
    """
    gv = np.maximum(np.asarray(gv, dtype=float), 0.0).copy()
    if v_start is not None:
        gv[0] = min(gv[0], v_start) if merge == "scan" else v_start
    base = find_corners(gv, prominence=CORNER_PROMINENCE * float(np.max(gv, initial=0.0)))
    corner_set = set(base.tolist())
    added: set[int] = set()
    extra = set() if extra_corners is None else set(np.asarray(extra_corners, dtype=int).tolist())
    corner_set |= extra
    fixed_start = v_start is not None
    if merge == "scan" and pass_dips:
        keep = {0, len(gs) - 1} | extra
        corner_set = passed_corners(gs, gv, corner_set, keep, am, jm, span_limits)
    if jit.HAVE_NUMBA and merge == "scan" and len(gs) > 1:
        return _jmei_compiled(gs, gv, base, corner_set, am, jm, span_limits)
    # the bound the plan must stay under: the staircase lowers ``gv`` (the plan's input), but its
    # spans are safe under the bound it lowered, not under the lowered one (tested against that,
    # the staircase's own last step crosses and the staircase moves on point by point)
    gb = gv.copy()
    stair: set[int] = set()  # the staircase's corners: the spans between two cruise low
    plan = _plan_corners(gs, gv, corner_set, added, am, jm, merge, fixed_start, span_limits)
    prev: _CornerPlan | None = None
    gv_prev = gv
    cross: list = []
    for it in range(MAX_CROSS_ITER):
        # after the first round only the spans that differ from the last plan's (pieces or
        # bound), or crossed in it, can cross: the others have the same pieces, samples, bound
        cross = _changed_crossings(prev, plan, gs, gv, gv_prev, cross, gb)
        if not cross:
            break
        prev, gv_prev = plan, gv.copy()
        new = _limiting_points(gs, gv, cross, corner_set, stride=it >= STRIDE_AFTER)
        if not new or it == MAX_CROSS_ITER - 1:
            # the crossing sits between grid points already used as corners (or the iterations
            # ran out): the staircase fix, safe by construction (a wider staircase resolves a
            # crossing that moves on point by point in fewer iterations, but makes the plan
            # slower: 4.7 % on a random NURBS with a doubling width)
            steps = _staircase(gs, gv, cross)
            stair |= steps
            new |= steps
        corner_set |= new
        added |= new
        plan = _plan_corners(
            gs, gv, corner_set, added, am, jm, merge, fixed_start, span_limits, stair, None, plan
        )
    if stair:
        # a span next to the staircase that cruises high and still crosses: cruise low there
        cross = _changed_crossings(None, plan, gs, gv, gv, [], gb)
        if cross:
            low_from = {int(plan.ci[k]) for k in _crossed_spans(plan, gs, cross)}
            plan = _plan_corners(
                gs, gv, corner_set, added, am, jm, merge, fixed_start, span_limits, stair,
                low_from, plan,
            )  # fmt: skip
    return JmeiResult(
        profile=plan.profile,
        corners=len(base),
        corners_merged=int(np.sum(plan.merged)),
        corners_added=len(added),
        corner_s=gs[plan.ci],
        corner_v=plan.v_c,
        corner_piece=plan.anchors,
        found_s=gs[base],
        merged_s=gs[plan.ci][plan.merged],
    )


def _single_bell(
    s0: float, v0: float, v1: float, dist: float, vmax: float, am: float, jm: float
) -> FeedProfile | None:
    """One bell (a = 0 at both ends) from (s0, v0) to (s0 + dist, v1) under ``vmax`` with these
    limits, or None where it does not end there (no peak fits the distance)."""
    vp = float(_reachable_peaks(*(np.array([x]) for x in (v0, v1, dist, vmax)), am, jm)[0])
    pc = bell_pieces(v0, v1, vp, dist, am, jm)
    keep = pc.dt > 1e-12
    return _bell_profile(s0, v0, v1, dist, am, pc.dt[keep], pc.j[keep])


def _bell_profile(
    s0: float, v0: float, v1: float, dist: float, am: float, dt: np.ndarray, jj: np.ndarray
) -> FeedProfile | None:
    """The profile of a bell's pieces from (s0, v0, a = 0), or None where it does not end at
    (s0 + dist, v1, a = 0)."""
    if len(dt) == 0:
        return None
    s, v, a = integrate_pieces(s0, v0, 0.0, dt, jj)
    if (
        abs(s[-1] - s0 - dist) > 1e-9 * max(1.0, dist)
        or abs(v[-1] - v1) > 1e-6 * max(1.0, v1)
        or abs(a[-1]) > 1e-6 * max(1.0, am)
    ):
        return None
    return FeedProfile(t=np.concatenate(([0.0], np.cumsum(dt))), s=s, v=v, a=a[:-1], j=jj)


def _steepest_time(
    s0: float, v0: float, v1: float, dist: float, vmax: float, am: float, jm: float
) -> float:
    """The duration of :func:`_single_bell` with these arguments, or -1.0 where it is None (by
    the kernel without building the profile, with numba)."""
    if jit.HAVE_NUMBA:
        none = np.zeros(0)
        return float(_fused("_bell_time")(s0, v0, v1, dist, vmax, am, jm, none, none, False))
    bell = _single_bell(s0, v0, v1, dist, vmax, am, jm)
    return -1.0 if bell is None else bell.duration


def _gentlest_bell(
    gs: np.ndarray, gb: np.ndarray, ia: int, ib: int, v0: float, v1: float, am: float, jm: float
) -> FeedProfile | None:
    """The fastest bell from corner ``ia`` to ``ib`` with jerk jm·2⁻ᵏ (k ≤ ``RELAX_LEVELS``)
    that stays under the bound ``gb``: a lower jerk never makes a bell faster, so the smallest
    such k (bisection to ``RELAX_STEP``, the crossings being assumed to vanish as k grows)."""
    dist = float(gs[ib] - gs[ia])
    vmax = float(np.max(gb[ia : ib + 1]))
    sub_s, sub_b = gs[ia : ib + 1], gb[ia : ib + 1]
    if jit.HAVE_NUMBA:  # the same search in one kernel, then the bell it found
        k = _fused("_gentle_kernel")(
            float(gs[ia]),
            v0,
            v1,
            dist,
            vmax,
            am,
            jm,
            sub_s,
            sub_b * sub_b,
            float(RELAX_LEVELS),
            RELAX_STEP,
        )
        if k < 0.0:
            return None
        dt, jj = np.empty(7), np.empty(7)
        m = _fused("_bell_pieces")(v0, v1, dist, vmax, am, jm * 0.5**k, dt, jj)
        return _bell_profile(float(gs[ia]), v0, v1, dist, am, dt[:m], jj[:m])

    def under(k: float) -> FeedProfile | None:
        p = _single_bell(float(gs[ia]), v0, v1, dist, vmax, am, jm * 0.5**k)
        return p if p is not None and not _crossings(p, sub_s, sub_b) else None

    # the gentlest jerk whose transition between the corners still fits the span (lower ones
    # cannot end there): bisection on the scalar transition distance, no bell built
    k_fit = float(RELAX_LEVELS)
    if transition_distance_1(v0, v1, am, jm * 0.5**k_fit) > dist:
        lo_k, hi_k = 0.0, k_fit
        for _ in range(20):
            mid = 0.5 * (lo_k + hi_k)
            if transition_distance_1(v0, v1, am, jm * 0.5**mid) > dist:
                hi_k = mid
            else:
                lo_k = mid
        k_fit = lo_k
    best = under(k_fit)
    if best is None:
        return None
    first = under(0)
    if first is not None:
        return first
    lo, hi = 0.0, k_fit
    while hi - lo > RELAX_STEP:  # whole halvings first, then to RELAX_STEP of one
        mid = math.floor(0.5 * (lo + hi))
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        p = under(mid)
        if p is None:
            lo = mid
        else:
            hi, best = mid, p
    return best


def _interp1(x, xp, fp):
    # np.interp(x, xp, fp) for one x on a strictly increasing xp (numba helper: numpy's rule)
    n = xp.shape[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    j = _nb_bisect(xp, x, True) - 1
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    res = slope * (x - xp[j]) + fp[j]
    if np.isnan(res):
        res = slope * (x - xp[j + 1]) + fp[j + 1]
        if np.isnan(res) and fp[j] == fp[j + 1]:
            res = fp[j]
    return res


def _bell_pieces(v0, v1, dist, vmax, am, jm, dt, jj):
    # numba helper: scurve.bell_pieces of _single_bell (its peak by _peak_kernel) into dt, jj
    # (length 7), the pieces of dt ≤ 1e-12 dropped; returns how many are kept
    x = np.empty((6, 1))
    x[0, 0], x[1, 0], x[2, 0], x[3, 0], x[4, 0], x[5, 0] = v0, v1, dist, vmax, am, jm
    vp = _nb_peaks(x[0], x[1], x[2], x[3], x[4], x[5])[0]
    r = am * am / jm
    n = 0
    for leg in range(2):
        va, vb = (v0, vp) if leg == 0 else (vp, v1)
        dv = vb - va
        sgn = 1.0 if dv >= 0 else -1.0
        dv = abs(dv)
        if leg == 1:  # the cruise between the legs (bell_pieces)
            cruise = dist - _nb_tdist(v0, vp, am, jm, r) - _nb_tdist(vp, v1, am, jm, r)
            if cruise > 0.0 and vp > 0.0:
                dt[n], jj[n] = cruise / vp, 0.0
                n += 1
        if dv <= 0.0:
            continue
        if dv > r:
            tj = am / jm
            ta = dv / am - tj
            dt[n], jj[n] = tj, sgn * jm
            n += 1
            if ta > 0.0:
                dt[n], jj[n] = ta, sgn * 0.0
                n += 1
            dt[n], jj[n] = tj, sgn * -jm
            n += 1
        else:
            tj = np.sqrt(dv / jm)
            dt[n], jj[n] = tj, sgn * jm
            dt[n + 1], jj[n + 1] = tj, sgn * -jm
            n += 2
    m = 0
    for k in range(n):  # keep = dt > 1e-12
        if dt[k] > 1e-12:
            dt[m], jj[m] = dt[k], jj[k]
            m += 1
    return m


def _bell_time(s0, v0, v1, dist, vmax, am, jm, gs, gb2, test):
    # numba kernel of _single_bell(s0, v0, v1, dist, vmax, am, jm) and, if `test`, _crossings
    # against (gs, gb2 = gb²), with the same float operations: the bell's duration, or -1.0 where
    # it does not end at (dist, v1, a = 0), or -2.0 where it crosses the bound
    dt = np.empty(7)
    jj = np.empty(7)
    m = _nb_bell_pieces(v0, v1, dist, vmax, am, jm, dt, jj)
    if m == 0:
        return -1.0
    s = np.empty(m + 1)
    v = np.empty(m + 1)
    a = np.empty(m + 1)
    t = np.empty(m + 1)
    s[0], v[0], a[0], t[0] = s0, v0, 0.0, 0.0
    for k in range(m):
        h = dt[k]
        s[k + 1] = s[k] + h * (v[k] + h * (a[k] / 2.0 + h * jj[k] / 6.0))
        v[k + 1] = v[k] + h * (a[k] + h * jj[k] / 2.0)
        a[k + 1] = a[k] + h * jj[k]
        t[k + 1] = t[k] + h
    if (
        abs(s[m] - s0 - dist) > 1e-9 * max(1.0, dist)
        or abs(v[m] - v1) > 1e-6 * max(1.0, v1)
        or abs(a[m]) > 1e-6 * max(1.0, am)
    ):
        return -1.0
    if not test:
        return t[m]
    vm = v.copy()  # FeedProfile's v is clipped at 0
    for k in range(m + 1):
        vm[k] = max(v[k], 0.0)
    lim = 1.0 + 2 * CROSS_TOL
    ng = gs.shape[0]
    for k in range(m):  # probe_profile(per_interval=3, min_per_piece=6) of every piece
        first = _nb_bisect(gs, s[k], False)
        last = _nb_bisect(gs, s[k + 1], True)
        c = min(max(3 * (last - first + 1), 6), 100000)
        hk = t[k + 1] - t[k]
        for q in range(c):
            tau = (q / c) * hk
            sq = s[k] + tau * (vm[k] + tau * (a[k] / 2.0 + tau * jj[k] / 6.0))
            vq = vm[k] + tau * (a[k] + tau * jj[k] / 2.0)
            if vq * vq > _nb_interp1(sq, gs, gb2) * lim + 1e-12:
                return -2.0
    if vm[m] * vm[m] > _nb_interp1(s[m], gs, gb2) * lim + 1e-12:
        return -2.0
    sqa = np.empty(ng)  # the grid points exactly (velocity_at_s, one inversion call)
    ha = np.empty(ng)
    s0a = np.empty(ng)
    v0a = np.empty(ng)
    a0a = np.empty(ng)
    ja = np.empty(ng)
    for g in range(ng):
        sq = min(max(gs[g], s[0]), s[m])
        k = min(max(_nb_bisect(s, sq, True) - 1, 0), m - 1)
        sqa[g], ha[g], s0a[g], v0a[g], a0a[g], ja[g] = sq, t[k + 1] - t[k], s[k], vm[k], a[k], jj[k]
    vg = _nb_invert(sqa, ha, s0a, v0a, a0a, ja)
    for g in range(ng):
        if vg[g] * vg[g] > gb2[g] * lim + 1e-12:
            return -2.0
    return t[m]


def _gentle_kernel(s0, v0, v1, dist, vmax, am, jm, gs, gb2, levels, step):
    # numba kernel of _gentlest_bell's search: the k of the bell it returns, or -1.0 for None
    k_fit = levels
    jf = jm * 0.5**k_fit
    if _nb_tdist(v0, v1, am, jf, am * am / jf) > dist:
        lo_k, hi_k = 0.0, k_fit
        for _ in range(20):
            mid = 0.5 * (lo_k + hi_k)
            jf = jm * 0.5**mid
            if _nb_tdist(v0, v1, am, jf, am * am / jf) > dist:
                hi_k = mid
            else:
                lo_k = mid
        k_fit = lo_k
    if _nb_bell_time(s0, v0, v1, dist, vmax, am, jm * 0.5**k_fit, gs, gb2, True) < 0.0:
        return -1.0
    if _nb_bell_time(s0, v0, v1, dist, vmax, am, jm, gs, gb2, True) >= 0.0:
        return 0.0
    lo, hi, best = 0.0, k_fit, k_fit
    while hi - lo > step:
        mid = math.floor(0.5 * (lo + hi))
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        if _nb_bell_time(s0, v0, v1, dist, vmax, am, jm * 0.5**mid, gs, gb2, True) >= 0.0:
            hi, best = mid, mid
        else:
            lo = mid
    return best


def relax_staircases(
    res: JmeiResult,
    gs: np.ndarray,
    gb: np.ndarray,
    anchors: np.ndarray,
    am: float,
    jm: float,
    span_limits: SpanLimits | None = None,
) -> JmeiResult:
    """Staircases replaced by one gentler bell where that is faster.

    Where the bound rises or falls more slowly than a bell with the span's jerk (a chord-error
    bound along a gently curved stretch), the crossing loop adds limiting points and the profile
    becomes a staircase of bells with a = 0 at every step, far below the bound. Between two
    corners of the bound (``anchors``: the corners before any limiting point was added) with at
    least ``RELAX_MIN_CORNERS`` spans, one bell with the same corner speeds and a lower jerk
    (:func:`_gentlest_bell`) can follow the bound instead; the first and last few steps may be
    kept (``RELAX_TRIMS``). The fastest such bell that stays under ``gb`` replaces the steps it
    spans if it takes less time. Its jerk and acceleration are at most the span's (A, J), and it
    stays under the bound, so it keeps the limits the steps kept; the axis check measures it as
    any other profile.
    """
    prof = res.profile
    ci = np.searchsorted(gs, res.corner_s)
    ka = np.flatnonzero(np.isin(ci, anchors))
    groups = [(int(x), int(y)) for x, y in zip(ka[:-1], ka[1:]) if y - x >= RELAX_MIN_CORNERS]
    # the staircases with the most time to gain first, at most RELAX_GROUPS of them (each costs
    # a few bells and crossing tests), and only where a bell could gain RELAX_MIN_GAIN of the
    # steps' time: a bell rises, then falls, so it is at most the bound's unimodal envelope
    pot = []
    for x, y in groups:
        cur = float(prof.t[res.corner_piece[y]] - prof.t[res.corner_piece[x]])
        ride = _unimodal_time(gs[ci[x] : ci[y] + 1], gb[ci[x] : ci[y] + 1])
        pot.append((cur - ride) / cur if cur > 0.0 else 0.0)
    order = np.argsort(pot, kind="stable")[::-1][:RELAX_GROUPS]
    groups = sorted(groups[k] for k in order if pot[k] > RELAX_MIN_GAIN)
    room: dict[int, dict[tuple[int, int], tuple[float, float]]] = {}  # by trim, when needed
    swaps: list[tuple[int, int, int, int, FeedProfile]] = []
    for x, y in groups:
        best: tuple[float, int, int, FeedProfile] | None = None
        for trim in RELAX_TRIMS:
            px, py = x + trim, y - trim
            if py - px < 2:
                break
            ia, ib = int(ci[px]), int(ci[py])
            v0, v1 = float(res.corner_v[px]), float(res.corner_v[py])
            if ib - ia > 1 and float(np.min(gb[ia + 1 : ib])) < min(v0, v1):
                continue  # the bound dips below both ends: no bell fits under it
            cur = float(prof.t[res.corner_piece[py]] - prof.t[res.corner_piece[px]])
            if trim not in room:
                room[trim] = _group_limits(groups, ci, gb, am, jm, span_limits, trim)
            a_, j_ = room[trim][(ia, ib)]
            dist = float(gs[ib] - gs[ia])
            if transition_distance_1(v0, v1, a_, j_) > dist:
                continue  # no bell with these limits joins the two corners
            top = float(np.max(gb[ia : ib + 1]))
            fast = _steepest_time(float(gs[ia]), v0, v1, dist, top, a_, j_)
            gain_cap = cur - fast if fast >= 0.0 else 0.0
            if gain_cap <= 1e-9 * cur or (best is not None and gain_cap <= best[0]):
                continue  # not even the steepest bell would beat the steps (or the best trim)
            bell = _gentlest_bell(gs, gb, ia, ib, v0, v1, a_, j_)
            if bell is None:
                continue
            gain = cur - bell.duration
            if gain > 1e-9 * cur and (best is None or gain > best[0]):
                best = (gain, px, py, bell)
                break  # the least trimmed bell that gains: more trims keep more steps
        if best is not None:
            _, px, py, bell = best
            swaps.append((px, py, int(res.corner_piece[px]), int(res.corner_piece[py]), bell))
    if not swaps:
        return res
    return _swap_pieces(res, swaps)


def _unimodal_time(s: np.ndarray, b: np.ndarray) -> float:
    """Time along the highest unimodal feed under the bound ``b`` (rising to the bound's
    maximum, then falling): a lower bound on any bell's time between these points."""
    if len(s) < 2:
        return 0.0
    p = int(np.argmax(b))
    env = np.concatenate(
        (np.minimum.accumulate(b[: p + 1][::-1])[::-1], np.minimum.accumulate(b[p:])[1:])
    )
    mid = 0.5 * (env[1:] + env[:-1])
    return float(np.sum(np.diff(s) / np.maximum(mid, 1e-9)))


def _group_limits(
    groups: list[tuple[int, int]],
    ci: np.ndarray,
    gb: np.ndarray,
    am: float,
    jm: float,
    span_limits: SpanLimits | None,
    trim: int,
) -> dict[tuple[int, int], tuple[float, float]]:
    """(A, J) of the spans :func:`relax_staircases` may try with this trim, by their grid
    points: one call of ``span_limits`` (the spans of one trim are disjoint, so their ends,
    sorted, pair up as consecutive corners)."""
    pairs = [(int(ci[x + trim]), int(ci[y - trim])) for x, y in groups if y - x - 2 * trim >= 2]
    if span_limits is None or not pairs:
        return {p: (float(am), float(jm)) for p in pairs}
    ends = np.unique(np.array(pairs, dtype=int).ravel())
    a_s, j_s = span_limits(ends, gb)
    at = {int(e): k for k, e in enumerate(ends[:-1])}
    return {(ia, ib): (float(a_s[at[ia]]), float(j_s[at[ia]])) for ia, ib in pairs}


def _swap_pieces(res: JmeiResult, swaps: list) -> JmeiResult:
    """``res`` with the pieces between corners px and py replaced by each swap's bell (sorted,
    disjoint); the pieces kept keep their times, shifted by what the bells before them saved."""
    prof = res.profile
    t_, s_, v_, a_, j_ = [], [], [], [], []
    drop = np.zeros(len(res.corner_s), dtype=bool)
    shift = np.zeros(prof.pieces + 1, dtype=int)
    last, off = 0, 0.0
    for px, py, p0, p1, bell in swaps:
        t_.append(prof.t[last:p0] + off)
        s_.append(prof.s[last:p0])
        v_.append(prof.v[last:p0])
        a_.append(prof.a[last:p0])
        j_.append(prof.j[last:p0])
        t0 = float(prof.t[p0] + off)
        t_.append(t0 + bell.t[:-1])
        s_.append(bell.s[:-1])
        v_.append(bell.v[:-1])
        a_.append(bell.a)
        j_.append(bell.j)
        off = t0 + bell.duration - float(prof.t[p1])
        last = p1
        drop[px + 1 : py] = True
        shift[p1:] += bell.pieces - (p1 - p0)
    t_.append(prof.t[last:] + off)
    s_.append(prof.s[last:])
    v_.append(prof.v[last:])
    a_.append(prof.a[last:])
    j_.append(prof.j[last:])
    keep = ~drop
    piece = res.corner_piece[keep]
    return replace(
        res,
        profile=FeedProfile(
            t=np.concatenate(t_),
            s=np.concatenate(s_),
            v=np.concatenate(v_),
            a=np.concatenate(a_),
            j=np.concatenate(j_),
        ),
        corner_s=res.corner_s[keep],
        corner_v=res.corner_v[keep],
        corner_piece=piece + shift[piece],
    )


def passed_corners(
    gs: np.ndarray,
    gv: np.ndarray,
    corner_set: set[int],
    keep: set[int],
    am: float,
    jm: float,
    span_limits: SpanLimits | None = None,
) -> set[int]:
    """The corners of the bound less those the profile passes without stopping to accelerate.

    A corner is where a bell ends with a = 0. Where the scan lowers a minimum of the bound to
    less than ``PASSED_SHARE`` of the bound there (a shallow dip between two deep ones: the speed
    reachable from the neighbour is far below it), a = 0 there would hold both bells next to it
    to that speed, while the profile can pass the dip still accelerating or decelerating. Such
    corners are dropped (again on the new spans until none is); a bell that then crosses the
    bound gets its limiting point as a corner, as any other. ``keep``: corners never dropped.
    """
    cs = set(corner_set)
    for _ in range(len(cs)):
        ci = np.asarray(sorted(cs), dtype=int)
        if len(ci) < 3:
            break
        if span_limits is not None:
            a_c, j_c = span_limits(ci, gv)
        else:
            a_c, j_c = _per_pair(am, len(ci) - 1), _per_pair(jm, len(ci) - 1)
        v_c, _ = scan_reachable(gv[ci], np.diff(gs[ci]), a_c, j_c)
        drop = set(ci[v_c < PASSED_SHARE * gv[ci]].tolist()) - keep
        if not drop:
            break
        cs -= drop
    return cs


def _jmei_compiled(
    gs: np.ndarray,
    gv: np.ndarray,
    base: np.ndarray,
    corner_set: set[int],
    am: float,
    jm: float,
    span_limits: SpanLimits | None,
) -> JmeiResult:
    """:func:`jmei`'s crossing loop with the scan merge in one numba kernel (:func:`_loop_kernel`,
    the same steps and float operations as the Python loop); ``span_limits`` (Python) is called
    from it as the Python loop calls it, constant ``am``, ``jm`` without. The span limits of
    :func:`~cnc_emu.planning.pipeline.axis_room` (their ``room`` attribute: the closure's cache
    and arrays) are computed in the kernel itself (:func:`_room_limits`: the same values)."""
    n = len(gs)
    corner = _mask(n, corner_set)
    gs = np.ascontiguousarray(gs, dtype=float)
    exact = span_limits is not None
    a_c, j_c = (0.0, 0.0) if exact else (float(am), float(jm))
    room = getattr(span_limits, "room", None) if exact else None
    in_kernel = room is not None
    kernel = _fused("_loop_kernel")
    before = getattr(_LIMITS, "fn", None)
    _LIMITS.fn = span_limits
    try:
        out = kernel(
            gs, gv, corner, a_c, j_c, exact, MAX_CROSS_ITER, STRIDE_AFTER, 2 * CROSS_TOL,
            room if in_kernel else _NO_ROOM, in_kernel,
        )  # fmt: skip
    finally:
        _LIMITS.fn = before
    ci, v_c, merged, anchors, t, s, v, a, j, n_added = out
    return JmeiResult(
        profile=FeedProfile(t=t, s=s, v=v, a=a, j=j),
        corners=len(base),
        corners_merged=int(np.sum(merged)),
        corners_added=int(n_added),
        corner_s=gs[ci],
        corner_v=v_c,
        corner_piece=anchors,
        found_s=gs[base],
        merged_s=gs[ci][merged],
    )


_LIMITS = threading.local()  # the span limits the running compiled loop calls (per thread)


def _limits_now(ci: np.ndarray, gv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The running compiled loop's span limits of the corners ``ci`` on the bound ``gv``."""
    am, jm = _LIMITS.fn(ci, gv)
    return np.ascontiguousarray(am, dtype=float), np.ascontiguousarray(jm, dtype=float)


def _bisect(a, x, right):
    # np.searchsorted(a, x, side="right" if right else "left") on a sorted array (numba
    # helper: one small function instead of numba's searchsorted at every call site)
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x or (right and a[mid] == x):
            lo = mid + 1
        else:
            hi = mid
    return lo


def _stable_order(s):
    # np.argsort(s, kind="stable") by insertion (numba helper, for nearly sorted s)
    order = np.arange(s.shape[0])
    for i in range(1, s.shape[0]):
        k = order[i]
        m = i
        while m > 0 and s[k] < s[order[m - 1]]:
            order[m] = order[m - 1]
            m -= 1
        order[m] = k
    return order


def _room_kernel(lo, hi, s, vv, t1, c2, c3, inv_t, al, jl, g, peak, a_mx, j_mx, floor_a, floor_j,
                 max_accel, max_jerk, bounded, f_corner, f_feed, f_speed):  # fmt: skip
    # numba kernel of pipeline.span_room_reference (here, beside the kernels that call it, so
    # that numba's cache, keyed on this file, is renewed with them); f_*: its FastStarts
    # cache (read and updated)
    n = lo.shape[0]
    am = np.empty(n)
    jm = np.empty(n)
    tj = a_mx / j_mx
    for i in range(n):
        a, b = lo[i], hi[i]
        vbuf = np.empty(b - a)
        ra = np.inf
        for q in range(b - a):
            k = a + q
            v = min(vv[k], peak[i])
            for side in range(2):
                # fastest_speed from the span's start (to the interval's far end) and from its
                # end (to the interval's near end)
                c = a if side == 0 else b
                v0 = g[c]
                if f_corner[side, k] == c and f_feed[side, k] == v0:
                    v = min(v, f_speed[side, k])  # as computed before from this corner
                    continue
                d = s[k + 1] - s[a] if side == 0 else s[b] - s[k]
                d = max(d, 0.0)
                s1 = v0 * tj + j_mx * (tj * tj * tj) / 6.0
                p, qq = 6.0 * v0 / j_mx, -6.0 * d / j_mx
                r = np.sqrt(qq * qq / 4.0 + (p * p * p) / 27.0)
                t = max(np.cbrt(-qq / 2.0 + r) + np.cbrt(-qq / 2.0 - r), 0.0)
                for _ in range(2):
                    t -= (j_mx * (t * t * t) / 6.0 + v0 * t - d) / (
                        0.5 * j_mx * t * t + v0 + 1e-300
                    )
                if d <= s1:
                    f = v0 + 0.5 * j_mx * t * t
                else:
                    va = v0 + 0.5 * a_mx * tj
                    f = np.sqrt(va * va + 2.0 * a_mx * max(d - s1, 0.0))
                f_corner[side, k], f_feed[side, k], f_speed[side, k] = c, v0, f
                v = min(v, f)
            v = v * (1.0 + 1e-9)
            vbuf[q] = v
            for x in range(t1.shape[1]):
                if t1[k, x] > 1e-12:
                    ra = min(ra, (al[x] - c2[k, x] * v * v) * inv_t[k, x])
        am[i] = min(max(ra, floor_a), max_accel)
        if not bounded:
            jm[i] = floor_j
            continue
        # the acceleration room costs jerk room (the mixed term): A_t is the one in
        # [ROOM_LOW·A_t, A_t] whose J_t(A_t) makes the transition of dv fastest (golden
        # section, span_room_reference); evaluation 0 is all of the acceleration room
        dv = peak[i] - min(g[a], g[b])
        x_lo, x_hi = ROOM_LOW * am[i], am[i]
        aa = am[i]
        t_c, t_d, x_c, x_d, best = 0.0, 0.0, 0.0, 0.0, np.inf
        left = False
        for trial in range(ROOM_TRIALS):
            if trial == 1:
                x_c = x_hi - GOLDEN * (x_hi - x_lo)
                aa = x_c
            elif trial == 2:
                x_d = x_lo + GOLDEN * (x_hi - x_lo)
                aa = x_d
            elif trial > 2:
                left = t_c < t_d
                if left:
                    x_hi, x_d, t_d = x_d, x_c, t_c
                    x_c = x_hi - GOLDEN * (x_hi - x_lo)
                    aa = x_c
                else:
                    x_lo, x_c, t_c = x_c, x_d, t_d
                    x_d = x_lo + GOLDEN * (x_hi - x_lo)
                    aa = x_d
            rj = np.inf
            for q in range(b - a):
                k = a + q
                v = vbuf[q]
                for x in range(t1.shape[1]):
                    if t1[k, x] > 1e-12:
                        rj = min(
                            rj,
                            (jl[x] - c3[k, x] * (v * v * v) - 3.0 * c2[k, x] * v * aa)
                            * inv_t[k, x],
                        )
            jt = min(max(rj, floor_j), max_jerk)
            if dv > aa * aa / jt:  # transition_time(v, v + dv)
                tt = aa / jt + dv / aa
            else:
                tt = 2.0 * np.sqrt(dv / jt)
            if trial == 0:
                jm[i] = jt
                best = tt
                if not (dv > 0.0 and x_lo < x_hi):
                    break
                continue
            if trial == 1:
                t_c = tt
            elif trial == 2:
                t_d = tt
            elif left:
                t_c = tt
            else:
                t_d = tt
            if tt < best:
                best = tt
                am[i], jm[i] = aa, jt
    return am, jm


def _room_limits(ci, gv, room):
    # numba: the span limits of pipeline.axis_room's closure `limits(ci, gv)` (its reference),
    # from its cache and arrays (`room`; the cache is updated as the closure updates it), with
    # the same kernels on the same spans: the same values
    seen_end, seen_am, seen_jm, vv_end, s, vv, t1, c2, c3, inv_t, al, jl, caps, bounded = room[:14]
    f_corner, f_feed, f_speed = room[14:]  # pipeline.FastStarts
    n = ci.shape[0] - 1
    am = np.empty(n)
    jm = np.empty(n)
    nn = 0
    for k in range(n):
        am[k] = seen_am[ci[k]]
        jm[k] = seen_jm[ci[k]]
        if seen_end[ci[k]] != ci[k + 1]:
            nn += 1
    if nn == 0:
        return am, jm
    new = np.empty(nn, dtype=np.int64)
    lo = np.empty(nn, dtype=np.int64)
    hi = np.empty(nn, dtype=np.int64)
    q = 0
    for k in range(n):
        if seen_end[ci[k]] != ci[k + 1]:
            new[q], lo[q], hi[q] = k, ci[k], ci[k + 1]
            q += 1
    # the peak of each new span with the machine's limits, below the top of the feed between
    # its corners (np.maximum.reduceat over [lo, hi) in the closure)
    top = np.empty(nn)
    v1 = np.empty(nn)
    v2 = np.empty(nn)
    dist = np.empty(nn)
    for q in range(nn):
        t = vv_end[lo[q]]
        for i in range(lo[q] + 1, hi[q]):
            t = max(t, vv_end[i])
        top[q] = t
        v1[q], v2[q], dist[q] = gv[lo[q]], gv[hi[q]], s[hi[q]] - s[lo[q]]
    peak = _nb_peaks(v1, v2, dist, top, np.full(nn, caps[0]), np.full(nn, caps[1]))
    a_mx, j_mx, floor_a, floor_j = caps[0], caps[1], caps[2], caps[3]
    am_new, jm_new = _nb_room(lo, hi, s, vv, t1, c2, c3, inv_t, al, jl, gv, peak, a_mx, j_mx,
                              floor_a, floor_j, a_mx, j_mx, bounded, f_corner, f_feed,
                              f_speed)  # fmt: skip
    for q in range(nn):
        am[new[q]], jm[new[q]] = am_new[q], jm_new[q]
        seen_end[lo[q]], seen_am[lo[q]], seen_jm[lo[q]] = hi[q], am_new[q], jm_new[q]
    return am, jm


def _plan_step(gs, gv, corner, stair, low_from, any_stair, floor_a, floor_j, exact, p_ci, pk,
               room, in_kernel):  # fmt: skip
    # _plan_corners on masks (numba): the corner indices, their bound and the plan
    ci = np.flatnonzero(corner)
    if exact and in_kernel:
        am, jm = _nb_room_limits(ci, gv, room)  # axis_room's limits, computed here
    elif exact:
        # the caller's span limits (Python, the same call as the Python loop makes)
        with _objmode(am="float64[::1]", jm="float64[::1]"):
            am, jm = _limits_now(ci, gv)
    else:
        am = np.full(ci.shape[0] - 1, floor_a)
        jm = np.full(ci.shape[0] - 1, floor_j)
    v_in = np.empty(ci.shape[0])
    for k in range(ci.shape[0]):
        v_in[k] = gv[ci[k]]
    lowc = np.zeros(ci.shape[0] - 1, dtype=np.bool_)
    if any_stair:
        for k in range(ci.shape[0] - 1):
            lowc[k] = (stair[ci[k]] and stair[ci[k + 1]]) or low_from[ci[k]]
    out = _nb_plan(gs, gv, ci, v_in, am, jm, lowc, p_ci, pk)
    return ci, v_in, out


def _limit_kernel(gs, gv, cross, corner, stride, new):
    # numba kernel of _limiting_points: marks the new points in `new`, returns their count
    n = gv.shape[0]
    count = 0
    for r in range(cross.shape[0]):
        s_star = cross[r, 0]
        a = _nb_bisect(gs, cross[r, 2], False)
        b = _nb_bisect(gs, cross[r, 3], False)
        k = min(max(_nb_bisect(gs, s_star, False), 1), n - 1)
        if not abs(gs[k] - s_star) < abs(gs[k - 1] - s_star):
            k -= 1  # the nearer of the two grid points around the worst point
        if stride and b - a > 2:
            step = max(1, (b - a) // RUN_CORNERS)
            for i in range(a, b, step):
                if not corner[i] and not new[i]:
                    new[i] = True
                    count += 1
        # extend over a flat stretch of the bound (_flat_end both ways)
        lim = gv[k] * (1.0 + 1e-3)
        lo = k
        while lo - 1 >= 0 and gv[lo - 1] <= lim:
            lo -= 1
        hi = k
        while hi + 1 < n and gv[hi + 1] <= lim:
            hi += 1
        for i in (k, lo, hi):
            if not corner[i] and not new[i]:
                new[i] = True
                count += 1
    return count


def _stair_kernel(gs, gv, cross, stair, new, pad):
    # numba kernel of _staircase (lowers gv in place, marks its points in `stair` and `new`)
    n = gv.shape[0]
    for r in range(cross.shape[0]):
        ia = max(_nb_bisect(gs, cross[r, 2], False) - pad, 1)
        ib = min(_nb_bisect(gs, cross[r, 3], False) + pad, n - 2)
        if ib < ia:
            continue
        low = np.empty(ib - ia + 1)
        for k in range(ia, ib + 1):
            x = gv[k - 1] if gv[k - 1] <= gv[k] else gv[k]
            low[k - ia] = x if x <= gv[k + 1] else gv[k + 1]
        for k in range(ia, ib + 1):
            gv[k] = low[k - ia]
            stair[k] = True
            new[k] = True


def _loop_kernel(gs, gv, corner, floor_a, floor_j, exact, max_iter, stride_after, tol2, room,
                 in_kernel):  # fmt: skip
    # numba kernel of jmei's crossing loop with the scan merge: the same steps as the Python
    # loop, on masks of the grid points instead of sets
    n = gs.shape[0]
    corner = corner.copy()
    added = np.zeros(n, dtype=np.bool_)
    stair = np.zeros(n, dtype=np.bool_)
    low_from = np.zeros(n, dtype=np.bool_)
    any_stair = n < 0  # False (not a literal: one compiled signature of the callees)
    none = (np.zeros((0, 8)), np.zeros((0, 65)), np.zeros((0, 65), np.bool_),
            np.zeros(0, np.bool_), np.zeros((0, 3)), np.zeros((0, 45)),
            np.zeros(1, np.bool_))  # fmt: skip
    no_ci = np.zeros(0, np.int64)
    ci, v_in, out = _nb_plan_step(
        gs, gv, corner, stair, low_from, any_stair, floor_a, floor_j, exact, no_ci, none, room,
        in_kernel,
    )  # fmt: skip
    gv_prev = gv.copy()
    gb = gv.copy()  # the bound to stay under (the staircase lowers gv; see jmei)
    cross = np.zeros((0, 4))
    has_prev = False
    p_ci = ci
    p_rows = out[2]
    for it in range(max_iter):
        v_c, d, rows, anchors, t, s, v, a, j, pk = out
        if j.shape[0] == 0:
            break
        cross = _nb_cross(gs, gv, gv_prev, gb, ci, anchors, rows, s, v, a, j, d, has_prev, p_ci,
                          p_rows, cross[:, 2].copy(), tol2)  # fmt: skip
        if cross.shape[0] == 0:
            break
        has_prev = True
        p_ci, p_rows = ci, rows
        gv_prev = gv.copy()
        new = np.zeros(n, dtype=np.bool_)
        count = _nb_limit(gs, gv, cross, corner, it >= stride_after, new)
        if count == 0 or it == max_iter - 1:
            _nb_stair(gs, gv, cross, stair, new, 2)
            any_stair = any_stair or np.any(stair)
        for i in range(n):
            if new[i]:
                corner[i] = True
                added[i] = True
        ci, v_in, out = _nb_plan_step(
            gs, gv, corner, stair, low_from, any_stair, floor_a, floor_j, exact, ci, pk, room,
            in_kernel,
        )  # fmt: skip
    if any_stair:
        # a span next to the staircase that cruises high and still crosses: cruise low there
        v_c, d, rows, anchors, t, s, v, a, j, pk = out
        if j.shape[0] > 0:
            has_prev = n < 0  # every span (False, not a literal: one compiled signature)
            cross = _nb_cross(gs, gv, gv, gb, ci, anchors, rows, s, v, a, j, d, has_prev, ci[:0],
                              rows[:0], np.zeros(0), tol2)  # fmt: skip
            if cross.shape[0] > 0:
                sc = np.empty(ci.shape[0])
                for k in range(ci.shape[0]):
                    sc[k] = gs[ci[k]]
                last = ci.shape[0] - 2
                for r in range(cross.shape[0]):
                    lo = min(max(_nb_bisect(sc, cross[r, 2], True) - 1, 0), last)
                    hi = min(max(_nb_bisect(sc, cross[r, 3], True) - 1, 0), last)
                    for k in range(lo, hi + 1):
                        low_from[ci[k]] = True
                ci, v_in, out = _nb_plan_step(
                    gs, gv, corner, stair, low_from, any_stair, floor_a, floor_j, exact, ci, pk,
                    room, in_kernel,
                )  # fmt: skip
    v_c, d, rows, anchors, t, s, v, a, j, pk = out
    merged = np.zeros(ci.shape[0], dtype=np.bool_)
    for k in range(ci.shape[0]):
        merged[k] = v_c[k] < v_in[k] and not added[ci[k]]
    n_added = 0
    for i in range(n):
        if added[i]:
            n_added += 1
    return ci, v_c, merged, anchors, t, s, v, a, j, n_added


def _staircase(gs: np.ndarray, gv: np.ndarray, cross: list, pad: int = 2) -> set[int]:
    """Make every grid point around the crossing runs a corner at the lowest bound of its
    neighbours (lowering ``gv`` in place). Then no span has a peak above its corners and every
    span's feed stays below min(gv_i, gv_i+1), which the bound (linear in v² between grid
    points) does not go under: the crossing cannot come back."""
    out: set[int] = set()
    for _, _, s_a, s_b in cross:
        ia, ib = np.searchsorted(gs, [s_a, s_b])
        ia, ib = max(int(ia) - pad, 1), min(int(ib) + pad, len(gs) - 2)
        ks = np.arange(ia, ib + 1)
        gv[ks] = np.minimum(np.minimum(gv[ks - 1], gv[ks]), gv[ks + 1])
        out |= set(ks.tolist())
    return out


@dataclass(frozen=True, slots=True)
class _CornerPlan:
    profile: FeedProfile
    anchors: np.ndarray
    ci: np.ndarray
    v_c: np.ndarray
    merged: np.ndarray
    rows: np.ndarray  # (spans, 45) each span's slots (:func:`_build_spans`)
    dt: np.ndarray  # piece durations
    # what the compiled plan keeps for the next (:func:`_plan_kernel`): per span its inputs,
    # peak bisection, slots; per corner its speeds before, between and after the scan
    peaks: tuple | None = None


def _changed_crossings(
    prev: _CornerPlan | None,
    plan: _CornerPlan,
    gs: np.ndarray,
    gv: np.ndarray,
    gv_prev: np.ndarray,
    prev_cross: list,
    gb: np.ndarray | None = None,
) -> list[tuple[float, float, float, float]]:
    """:func:`_crossings` of ``plan`` inside its spans (the corners are at most the bound by
    construction: at the corner grid points the profile's feed is the corner speed, and testing
    its numerical inversion there finds noise, e.g. 1e-6 mm/s above a zero bound at a window's
    end). With ``prev``, only the spans that may cross: new spans, spans whose slots or bound
    changed since ``prev``, and spans of ``prev`` that crossed (the same runs, in the same
    order, as testing every span). ``gv``: the plan's bound (``gv_prev`` the last plan's);
    ``gb``: the bound the feed is tested against (default ``gv``)."""
    ci = plan.ci
    gb = gv if gb is None else gb
    if jit.HAVE_NUMBA and plan.profile.pieces > 0:
        if prev is None:
            cp, prows, gvp, s_hit = ci[:0], plan.rows[:0], gv, np.zeros(0)
        else:
            cp, prows, gvp = prev.ci, prev.rows, gv_prev
            s_hit = np.asarray([c[2] for c in prev_cross], dtype=float)
        p = plan.profile
        runs = _fused("_cross_kernel")(
            gs, gv, gvp, gb, ci, plan.anchors, plan.rows, p.s, p.v, p.a, p.j, plan.dt,
            prev is not None, cp, prows, s_hit, 2 * CROSS_TOL,
        )  # fmt: skip
        return [tuple(r) for r in runs.tolist()]
    if prev is None:
        todo = np.arange(len(ci) - 1)
        return _crossings(
            plan.profile,
            gs,
            gb,
            plan.dt,
            _ranges(plan.anchors[todo], plan.anchors[todo + 1]),
            _ranges(ci[todo] + 1, ci[todo + 1]),
        )
    cp = prev.ci
    j = np.clip(np.searchsorted(cp, ci[:-1]), 0, max(len(cp) - 2, 0))
    same = (cp[j] == ci[:-1]) & (cp[np.minimum(j + 1, len(cp) - 1)] == ci[1:])
    same &= np.all(plan.rows == prev.rows[np.minimum(j, len(prev.rows) - 1)], axis=1)
    # the bound on each span's grid points (both ends included)
    moved = np.concatenate(([0], np.cumsum(gv != gv_prev)))
    same &= moved[ci[1:] + 1] == moved[ci[:-1]]
    if prev_cross:
        s_hit = np.asarray([c[2] for c in prev_cross])
        k_prev = np.clip(np.searchsorted(gs[cp], s_hit, side="right") - 1, 0, len(cp) - 2)
        hit = np.zeros(len(cp), dtype=bool)
        hit[k_prev] = True
        same &= ~hit[j]
    todo = np.flatnonzero(~same)
    if len(todo) == 0:
        return []
    lo, hi = plan.anchors[todo], plan.anchors[todo + 1]
    pieces = _ranges(lo, hi)
    points = _ranges(ci[todo] + 1, ci[todo + 1])
    return _crossings(plan.profile, gs, gb, plan.dt, pieces, points)


def _cross_kernel(gs, gv, gv_prev, gb, ci, anchors, rows, ps, pv, pa, pj, dt, has_prev, cp, prows,
                  s_hit, tol2):  # fmt: skip
    # numba kernel of _changed_crossings: which spans to test, then _crossings on them (against
    # the bound gb)
    n = ci.shape[0] - 1
    todo = np.ones(n, dtype=np.bool_)
    if has_prev:
        ncp = cp.shape[0]
        hit = np.zeros(ncp, dtype=np.bool_)
        gcp = np.empty(ncp)
        for q in range(ncp):
            gcp[q] = gs[cp[q]]
        for h in range(s_hit.shape[0]):
            kp = _nb_bisect(gcp, s_hit[h], True) - 1
            kp = min(max(kp, 0), ncp - 2)
            hit[kp] = True
        moved = np.zeros(gv.shape[0] + 1, dtype=np.int64)
        for i in range(gv.shape[0]):
            moved[i + 1] = moved[i] + (1 if gv[i] != gv_prev[i] else 0)
        jmax = max(ncp - 2, 0)
        for k in range(n):
            jk = _nb_bisect(cp, ci[k], False)
            jk = min(max(jk, 0), jmax)
            same = cp[jk] == ci[k] and cp[min(jk + 1, ncp - 1)] == ci[k + 1]
            if same:
                r = min(jk, prows.shape[0] - 1)
                for m in range(rows.shape[1]):
                    if rows[k, m] != prows[r, m]:
                        same = False
                        break
            same = same and moved[ci[k + 1] + 1] == moved[ci[k]] and not hit[jk]
            todo[k] = not same
    # the pieces and the inner grid points of the spans to test
    npc = 0
    nq = 0
    for k in range(n):
        if todo[k]:
            npc += anchors[k + 1] - anchors[k]
            nq += max(ci[k + 1] - ci[k] - 1, 0)
    sel = np.empty(npc, dtype=np.int64)
    gq = np.empty(nq)
    i = 0
    q = 0
    for k in range(n):
        if todo[k]:
            for m in range(anchors[k], anchors[k + 1]):
                sel[i] = m
                i += 1
            for g in range(ci[k] + 1, ci[k + 1]):
                gq[q] = gs[g]
                q += 1
    # probe_profile(per_interval=3, min_per_piece=6) on the pieces
    counts = np.empty(npc, dtype=np.int64)
    h = np.empty(npc)
    for i in range(npc):
        first = _nb_bisect(gs, ps[sel[i]], False)
        last = _nb_bisect(gs, ps[sel[i] + 1], True)
        counts[i] = min(max(3 * (last - first + 1), 6), 100000)
        h[i] = dt[sel[i]]
    # (_nb_probe's samples, their s and v only)
    m1 = 0
    for i in range(npc):
        m1 += counts[i]
    s1 = np.empty(m1)
    v1 = np.empty(m1)
    i = 0
    for q in range(npc):
        k, c, hk = sel[q], counts[q], h[q]
        s0, v0, a0, j0 = ps[k], pv[k], pa[k], pj[k]
        for m in range(c):
            tau = (m / c) * hk
            s1[i] = s0 + tau * (v0 + tau * (a0 / 2.0 + tau * j0 / 6.0))
            v1[i] = v0 + tau * (a0 + tau * j0 / 2.0)
            i += 1
    # velocity_at_s at the grid points, inverted only where it can matter: on a piece of
    # constant feed it is the piece's feed (the inversion gives it exactly), and where the
    # piece's feed provably stays below the crossing threshold at the point it is left at 0
    # (not above the bound, as the inverted feed would not be; no other use of it). The feed's
    # range over the piece bounds the time the piece passes the point, and the feed over that
    # part of the piece bounds the inverted feed (the inversion's tolerances added)
    npcs = pj.shape[0]
    sq = np.empty(nq)
    hq, s0q, v0q, a0q, jq = np.empty(nq), np.empty(nq), np.empty(nq), np.empty(nq), np.empty(nq)
    v2 = np.zeros(nq)
    need = np.empty(nq, dtype=np.int64)
    nn = 0
    q = 0
    for k in range(n):
        if not todo[k]:
            continue
        for g in range(ci[k] + 1, ci[k + 1]):
            x = gq[q]
            if x < ps[0]:
                x = ps[0]
            if x > ps[-1]:
                x = ps[-1]
            kq = _nb_bisect(ps, x, True) - 1
            kq = min(max(kq, 0), npcs - 1)
            h0, v0, a0, j0 = dt[kq], pv[kq], pa[kq], pj[kq]
            if a0 == 0.0 and j0 == 0.0:
                v2[q] = v0
            else:
                hi = v0
                lo = v0
                ve = v0 + h0 * (a0 + h0 * j0 / 2.0)
                hi = max(hi, ve)
                lo = min(lo, ve)
                if j0 != 0.0:
                    tv = -a0 / j0
                    if 0.0 < tv < h0:
                        vv = v0 + tv * (a0 + tv * j0 / 2.0)
                        hi = max(hi, vv)
                        lo = min(lo, vv)
                slack = 1e-9 * (abs(v0) + abs(a0) * h0 + abs(j0) * h0 * h0) + 1e-9
                top = max(abs(hi), abs(lo)) + slack
                lim = gb[g] * gb[g] * (1.0 + tol2) + 1e-12
                if not top * top < lim and lo > 0.0:
                    dx = x - ps[kq]
                    wide = 1e-9 * h0 + 8.0 * 2.220446049250313e-16 * max(abs(x), 1.0) / lo
                    tl = max(dx / hi - wide, 0.0)
                    tu = min(dx / lo + wide, h0)
                    if tl <= tu:
                        va = v0 + tl * (a0 + tl * j0 / 2.0)
                        vb = v0 + tu * (a0 + tu * j0 / 2.0)
                        t2 = max(abs(va), abs(vb))
                        if j0 != 0.0:
                            tv = -a0 / j0
                            if tl < tv < tu:
                                t2 = max(t2, abs(v0 + tv * (a0 + tv * j0 / 2.0)))
                        top = min(top, t2 + slack)
                if not top * top < lim:
                    sq[nn], hq[nn], s0q[nn], v0q[nn], a0q[nn], jq[nn] = x, h0, ps[kq], v0, a0, j0
                    need[nn] = q
                    nn += 1
            q += 1
    if nn > 0:
        vi = _nb_invert(sq[:nn], hq[:nn], s0q[:nn], v0q[:nn], a0q[:nn], jq[:nn])
        for m in range(nn):
            v2[need[m]] = vi[m]
    # the samples, then the grid points, in a stable sort by s: the samples sorted stably
    # (they are in order but where round-off reverses a step), merged with the grid points
    # (sorted: spans in order, inner points), a sample first where equal
    m1 = s1.shape[0]
    ordered = True
    for i in range(1, m1):
        if s1[i] < s1[i - 1]:
            ordered = False
            break
    if not ordered:
        order = _nb_stable_order(s1)
        s1 = s1[order]
        v1 = v1[order]
    s = np.empty(m1 + nq)
    v = np.empty(m1 + nq)
    i = 0
    q = 0
    for o in range(m1 + nq):
        if q >= nq or (i < m1 and not gq[q] < s1[i]):
            s[o], v[o] = s1[i], v1[i]
            i += 1
        else:
            s[o], v[o] = gq[q], v2[q]
            q += 1
    # b² = np.interp(s, gs, gb²), the same operations as numpy's (s is sorted: the interval
    # g with gs[g] <= x < gs[g + 1] only moves on; its slope computed once)
    ng = gs.shape[0]
    b2 = np.empty(s.shape[0])
    g = 0
    g_at = -1
    slope = 0.0
    y0 = 0.0
    for i in range(s.shape[0]):
        x = s[i]
        if x < gs[0]:
            b2[i] = gb[0] * gb[0]
        elif x > gs[ng - 1]:
            b2[i] = gb[ng - 1] * gb[ng - 1]
        else:
            while g + 1 < ng and gs[g + 1] <= x:
                g += 1
            if g >= ng - 1 or gs[g] == x:
                b2[i] = gb[g] * gb[g]
            else:
                if g != g_at:
                    y0 = gb[g] * gb[g]
                    y1 = gb[g + 1] * gb[g + 1]
                    slope = (y1 - y0) / (gs[g + 1] - gs[g])
                    g_at = g
                b2[i] = slope * (x - gs[g]) + y0
    # the runs of consecutive samples above the bound
    ns = s.shape[0]
    out = np.empty(((ns + 1) // 2, 4))
    nr = 0
    i = 0
    while i < ns:
        if not v[i] * v[i] > b2[i] * (1.0 + tol2) + 1e-12:
            i += 1
            continue
        a = i
        best = -1.0
        kb = i
        while i < ns and v[i] * v[i] > b2[i] * (1.0 + tol2) + 1e-12:
            r = v[i] / np.sqrt(max(b2[i], 1e-300))
            if r > best:  # the first of the largest (np.argmax)
                best = r
                kb = i
            i += 1
        out[nr, 0], out[nr, 1], out[nr, 2], out[nr, 3] = s[kb], best, s[a], s[i - 1]
        nr += 1
    out = out[:nr].copy()
    return out


def _crossed_spans(plan: _CornerPlan, gs: np.ndarray, cross: list) -> set[int]:
    """Indices of the spans of ``plan`` that the crossing runs touch."""
    s_c = gs[plan.ci]
    last = len(plan.ci) - 2
    a = np.clip(np.searchsorted(s_c, [c[2] for c in cross], side="right") - 1, 0, last)
    b = np.clip(np.searchsorted(s_c, [c[3] for c in cross], side="right") - 1, 0, last)
    return {int(k) for lo, hi in zip(a, b) for k in range(lo, hi + 1)}


def _ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The integers of [lo[i], hi[i]) for every i, concatenated."""
    n = np.maximum(hi - lo, 0)
    if not np.any(n):
        return np.zeros(0, dtype=int)
    start = np.repeat(lo - (np.cumsum(n) - n), n)
    return start + np.arange(int(np.sum(n)))


def _plan_corners(
    gs: np.ndarray,
    gv: np.ndarray,
    corner_set: set[int],
    added: set[int],
    am: float,
    jm: float,
    merge: str,
    fixed_start: bool,
    span_limits: SpanLimits | None = None,
    stair: set[int] | None = None,
    low_from: set[int] | None = None,
    prev: _CornerPlan | None = None,
) -> _CornerPlan:
    """Corner speeds (Algorithm 1 / scan), peaks (Algorithm 2) and the bells for one corner set
    (spans between two corners of ``stair``, and the spans that start at a corner of
    ``low_from``, cruise at their lower speed). ``prev``: the last plan of the same bound, whose
    peak bisections the compiled plan takes over where a span and its inputs are the same."""
    ci = np.asarray(sorted(corner_set), dtype=int)
    v_c = gv[ci].copy()
    if span_limits is not None:
        am, jm = span_limits(ci, gv)
    else:
        am, jm = _per_pair(am, len(ci) - 1), _per_pair(jm, len(ci) - 1)
    hard = ~_mask(len(gs), added)[ci]
    low = None
    if stair or low_from:
        # between two staircase corners the feed must stay at the lower corner's speed (that
        # is the staircase's guarantee); elsewhere a plain span cruises at its higher speed
        at = _mask(len(gs), stair)[ci]
        low = (at[:-1] & at[1:]) | _mask(len(gs), low_from)[ci[:-1]]
    if jit.HAVE_NUMBA and len(ci) > 1:
        return _plan_compiled(gs, gv, ci, v_c, hard, am, jm, merge, fixed_start, low, prev)
    s_c = gs[ci]
    dist = np.diff(s_c)
    if merge == "scan":
        v_c, merged = scan_reachable(v_c, dist, am, jm)
        merged &= hard  # count the corners of the bound only, not added limiting points
    else:
        # Algorithm 1 on the corners of the bound; added limiting points are then made
        # consistent by the reachability scan (which also guarantees every pair fits)
        merged = _paper_merge(v_c, s_c, hard, am, jm, fixed_start)
        v_c, _ = scan_reachable(v_c, dist, am, jm)
    # boundary value F_m: the largest bound at grid points between two corners
    fm = np.maximum(v_c[:-1], v_c[1:])
    inner = np.flatnonzero(np.diff(ci) > 1)
    if len(inner):
        # the maximum of gv over ci[k] + 1 .. ci[k + 1] - 1 of each span with inner points:
        # reduceat over gv[ci[k] + 1 :] at the span starts (its last block runs to the end)
        tops = np.maximum.reduceat(gv, np.stack((ci[inner] + 1, ci[inner + 1])).T.ravel())[::2]
        fm[inner] = np.maximum(fm[inner], tops)
    peaks = _reachable_peaks(v_c[:-1], v_c[1:], dist, fm, am, jm)
    floor = np.minimum(np.minimum.reduceat(gv[: ci[-1] + 1], ci[:-1]), gv[ci[1:]])
    prof, anchors, rows, d = _build_spans(s_c, v_c, peaks, am, jm, low, floor)
    return _CornerPlan(prof, anchors, ci, v_c, merged, rows, d)


def _paper_merge(
    v_c: np.ndarray,
    s_c: np.ndarray,
    hard: np.ndarray,
    am: np.ndarray,
    jm: np.ndarray,
    fixed_start: bool,
) -> np.ndarray:
    """Algorithm 1 on the corners of the bound (``hard``; the ends count as such): lowers
    ``v_c`` in place and returns the corners it lowered."""
    hard = hard.copy()
    hard[0] = hard[-1] = True
    hk = np.flatnonzero(hard)
    fixed = np.zeros(len(hk), dtype=bool)
    fixed[0] = fixed_start
    # a pair of corners of the bound spans one or more spans: their smallest limits
    am_h = np.minimum.reduceat(am, hk[:-1]) if len(hk) > 1 else am[:0]
    jm_h = np.minimum.reduceat(jm, hk[:-1]) if len(hk) > 1 else jm[:0]
    v_h, merged_h = merge_severe(v_c[hk], np.diff(s_c[hk]), am_h, jm_h, fixed)
    v_c[hk] = v_h
    merged = np.zeros(len(v_c), dtype=bool)
    merged[hk] = merged_h
    return merged


def _plan_compiled(
    gs: np.ndarray,
    gv: np.ndarray,
    ci: np.ndarray,
    v_c: np.ndarray,
    hard: np.ndarray,
    am: np.ndarray,
    jm: np.ndarray,
    merge: str,
    fixed_start: bool,
    low: np.ndarray | None,
    prev: _CornerPlan | None,
) -> _CornerPlan:
    """:func:`_plan_corners` after its corner set: the scan, the peaks and the spans in one
    numba kernel (:func:`_plan_kernel`: the same float operations as the reference)."""
    n = len(ci) - 1
    if merge != "scan":
        merged = _paper_merge(v_c, gs[ci], hard, am, jm, fixed_start)  # lowers v_c
    lowc = np.zeros(n, dtype=np.bool_) if low is None else np.asarray(low, dtype=np.bool_)
    if prev is None or prev.peaks is None:
        pc = (ci[:0], _NO_PLAN)
    else:
        pc = (prev.ci, prev.peaks)
    out = _fused("_plan_kernel")(
        gs,
        gv,
        ci,
        v_c,
        np.ascontiguousarray(am, dtype=float),
        np.ascontiguousarray(jm, dtype=float),
        lowc,
        *pc,
    )
    v_out, dt, rows, anchors, t, s, v, a, j, peaks = out
    if merge == "scan":
        merged = (v_out < v_c) & hard  # the corners of the bound only, not limiting points
    prof = FeedProfile(t=t, s=s, v=v, a=a, j=j)
    return _CornerPlan(prof, anchors, ci, v_out, merged, rows, dt, peaks)


def _plan_kernel(gs, gv, ci, v_in, am, jm, lowc, prev_ci, prev):
    # numba kernel of _plan_corners' plan. prev: what the last plan (corners prev_ci) kept of
    # its spans and corners (see the end); where a span, its inputs and its corner speeds are
    # the same, its scan steps, peak bisection and slots are taken over (the same operations
    # on the same inputs: the same results)
    prev_in, prev_path, prev_done, prev_ok, prev_vc, prev_rows, prev_tiny = prev
    n = ci.shape[0] - 1
    s_c = np.empty(n + 1)
    for k in range(n + 1):
        s_c[k] = gs[ci[k]]
    dist = np.empty(n)
    for k in range(n):
        dist[k] = s_c[k + 1] - s_c[k]
    # the last plan's corner at each corner (-1: none) and its spans that are the same
    ncp = prev_ci.shape[0]
    pm = np.full(n + 1, -1, dtype=np.int64)
    q = 0
    for k in range(n + 1):
        while q < ncp and prev_ci[q] < ci[k]:
            q += 1
        if q < ncp and prev_ci[q] == ci[k]:
            pm[k] = q
    same = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        r = pm[k]
        if r >= 0 and pm[k + 1] == r + 1 and r < prev_in.shape[0]:
            same[k] = dist[k] == prev_in[r, 2] and am[k] == prev_in[r, 4] and jm[k] == prev_in[r, 5]
    # scan_reachable (_scan_kernel's steps: forward, then backward)
    v_c = v_in.copy()
    for k in range(n):
        r = pm[k]
        if same[k] and v_c[k] == prev_vc[r, 1] and v_c[k + 1] == prev_vc[r + 1, 0]:
            v_c[k + 1] = prev_vc[r + 1, 1]
        else:
            v_c[k + 1] = _nb_scan_step(v_c[k], v_c[k + 1], am[k], jm[k], dist[k])
    v_fwd = v_c.copy()
    for k in range(n - 1, -1, -1):
        r = pm[k]
        if same[k] and v_c[k + 1] == prev_vc[r + 1, 2] and v_c[k] == prev_vc[r, 1]:
            v_c[k] = prev_vc[r, 2]
        else:
            v_c[k] = _nb_scan_step(v_c[k + 1], v_c[k], am[k], jm[k], dist[k])
    p_vc = np.empty((n + 1, 3))
    for k in range(n + 1):
        p_vc[k, 0], p_vc[k, 1], p_vc[k, 2] = v_in[k], v_fwd[k], v_c[k]
    # F_m: the largest bound at the grid points between two corners, at least the corners
    fm = np.empty(n)
    smin = np.empty(n)  # the smallest bound over each span (corners' points included)
    for k in range(n):
        f = v_c[k] if v_c[k] >= v_c[k + 1] else v_c[k + 1]
        g = gv[ci[k]] if gv[ci[k]] <= gv[ci[k + 1]] else gv[ci[k + 1]]
        for i in range(ci[k] + 1, ci[k + 1]):
            if gv[i] > f:
                f = gv[i]
            if gv[i] < g:
                g = gv[i]
        fm[k] = f
        smin[k] = g
    v1 = v_c[:-1].copy()
    v2 = v_c[1:].copy()
    # _nb_peaks(v1, v2, dist, fm, am, jm) from each span's bisection path, taken over from the
    # last plan where the span and its inputs are the same
    p_in = np.empty((n, 8))
    p_path = np.empty((n, 65))
    p_done = np.empty((n, 65), dtype=np.bool_)
    p_ok = np.empty(n, dtype=np.bool_)
    for k in range(n):
        p_in[k, 0], p_in[k, 1], p_in[k, 2] = v1[k], v2[k], dist[k]
        p_in[k, 3], p_in[k, 4], p_in[k, 5] = fm[k], am[k], jm[k]
        r = pm[k] if same[k] else -1
        if r >= 0:
            for m in range(6):
                if p_in[k, m] != prev_in[r, m]:
                    r = -1
                    break
        if r >= 0:
            p_ok[k] = prev_ok[r]
            for m in range(65):  # (loops: row slices compile slowly)
                p_path[k, m], p_done[k, m] = prev_path[r, m], prev_done[r, m]
        else:
            x1, x2, x3, x4, x5, x6 = v1[k], v2[k], dist[k], fm[k], am[k], jm[k]
            p_ok[k] = _nb_peak_path(x1, x2, x3, x4, x5, x6, p_path[k], p_done[k])
    # the batch stops after the first step at which every span has converged (or after 64)
    steps = 64
    for it in range(1, 65):
        every = True
        for k in range(n):
            if not p_done[k, it]:
                every = False
                break
        if every:
            steps = it
            break
    vp = np.empty(n)
    for k in range(n):
        lo = v1[k] if v1[k] >= v2[k] else v2[k]
        hi = fm[k] if fm[k] >= lo else lo
        vp[k] = hi if p_ok[k] else p_path[k, steps]
        p_in[k, 6], p_in[k, 7] = vp[k], 1.0 if lowc[k] else 0.0
    # the spans' slots (_nb_spans), those of the same spans with the same speeds, peak and
    # cruise taken over; where a span needs a tiny peak, all as _spans_compiled does
    dt = np.zeros((n, 9))
    jj = np.zeros((n, 9))
    s0 = np.empty((n, 9))
    v0 = np.empty((n, 9))
    a0 = np.empty((n, 9))
    force = np.zeros(n, dtype=np.bool_)
    any_tiny = False
    for k in range(n):
        r = pm[k] if (same[k] and not prev_tiny[0]) else -1
        if r >= 0:
            for m in (0, 1, 4, 5, 6, 7):
                if p_in[k, m] != prev_in[r, m]:
                    r = -1
                    break
        if r >= 0:
            for m in range(9):
                dt[k, m], jj[k, m] = prev_rows[r, m], prev_rows[r, 9 + m]
                s0[k, m], v0[k, m] = prev_rows[r, 18 + m], prev_rows[r, 27 + m]
                a0[k, m] = prev_rows[r, 36 + m]
        elif _nb_span_slots(k, s_c, v_c, am, jm, lowc, vp, force, dt, jj, s0, v0, a0):
            any_tiny = True
    if any_tiny:
        force = np.zeros(n, dtype=np.bool_)
        dt, jj, s0, v0, a0, tiny = _nb_spans(s_c, v_c, am, jm, lowc, vp, force)
        nt = 0
        for k in range(n):
            if tiny[k]:
                nt += 1
        if nt > 0:
            # cannot cruise at rest: a bell with a tiny peak instead (as _spans_compiled)
            t1, t2, td, th = np.empty(nt), np.empty(nt), np.empty(nt), np.empty(nt)
            ta, tj = np.empty(nt), np.empty(nt)
            q = 0
            for k in range(n):
                if tiny[k]:
                    t1[q], t2[q], td[q] = v1[k], v2[k], dist[k]
                    hk = v1[k] if v1[k] >= v2[k] else v2[k]
                    cap = hk * 4 + 1.0  # _tiny_cap(hk, smin[k])
                    fl = smin[k] if smin[k] >= hk else hk
                    th[q] = cap if cap <= fl else fl
                    ta[q], tj[q] = am[k], jm[k]
                    q += 1
            vt = _nb_peaks(t1, t2, td, th, ta, tj)
            vp = vp.copy()
            q = 0
            for k in range(n):
                if tiny[k]:
                    vp[k] = vt[q]
                    q += 1
            dt, jj, s0, v0, a0, _ = _nb_spans(s_c, v_c, am, jm, lowc, vp, tiny)
    # _flatten_spans: the used slots (dt > 0) in order, the corner states snapped
    anchors = np.zeros(n + 1, dtype=np.int64)
    for k in range(n):
        c = 0
        for m in range(9):
            if dt[k, m] > 0.0:
                c += 1
        anchors[k + 1] = anchors[k] + c
    total = anchors[n]
    d = np.empty(total)
    s = np.empty(total + 1)
    v = np.empty(total + 1)
    a = np.empty(total)
    j = np.empty(total)
    i = 0
    for k in range(n):
        for m in range(9):
            if dt[k, m] > 0.0:
                d[i], s[i], v[i], a[i], j[i] = dt[k, m], s0[k, m], v0[k, m], a0[k, m], jj[k, m]
                i += 1
    s[total] = s_c[n]
    v[total] = v_c[n]
    for k in range(n + 1):
        s[anchors[k]] = s_c[k]
        v[anchors[k]] = v_c[k]
    t = np.empty(total + 1)
    t[0] = 0.0
    acc = 0.0
    for i in range(total):
        acc += d[i]
        t[i + 1] = acc
    for i in range(total + 1):
        if not v[i] >= 0.0:
            v[i] = 0.0
    rows = np.empty((n, 45))
    for k in range(n):
        for m in range(9):
            rows[k, m] = dt[k, m]
            rows[k, 9 + m] = jj[k, m]
            rows[k, 18 + m] = s0[k, m]
            rows[k, 27 + m] = v0[k, m]
            rows[k, 36 + m] = a0[k, m]
    p_tiny = np.zeros(1, dtype=np.bool_)
    p_tiny[0] = any_tiny
    return v_c, d, rows, anchors, t, s, v, a, j, (p_in, p_path, p_done, p_ok, p_vc, rows, p_tiny)


def _peak_path(x1, x2, d, vmax, ai, ji, path, done):
    """One span of :func:`_peak_kernel`: whether its highest peak fits (returned), the
    bisection's lower end ``path[k]`` after k steps and ``done[k]``, whether it has converged
    then (k = 1..64). The batch kernel stops after the first step at which all its spans have
    converged and returns each span's lower end there: the same result from these paths."""
    eps4 = 4.0 * 2.220446049250313e-16
    lo = x1 if x1 >= x2 else x2
    hi = vmax if vmax >= lo else lo
    a = lo
    b = hi
    ok = False
    r = ai * ai / ji
    path[0] = a
    done[0] = False
    for it in range(65):
        vp = hi if it == 0 else 0.5 * (a + b)
        fits = _nb_tdist(x1, vp, ai, ji, r) + _nb_tdist(vp, x2, ai, ji, r) <= d
        if it == 0:
            ok = fits
            continue
        a0, b0 = a, b
        if fits:
            a = vp
        else:
            b = vp
        path[it] = a
        done[it] = b - a <= eps4 * b
        if a == a0 and b == b0:  # stuck: the same state from here on
            for k in range(it + 1, 65):
                path[k] = a
                done[k] = done[it]
            break
    return ok


def _mask(n: int, points: set[int] | None) -> np.ndarray:
    """A mask of ``n`` grid points, True at ``points``."""
    out = np.zeros(n, dtype=bool)
    if points:
        out[np.fromiter(points, int, len(points))] = True
    return out


def _limiting_points(
    gs: np.ndarray, gv: np.ndarray, cross: list, corner_set: set[int], stride: bool
) -> set[int]:
    """Grid points to add as corners for the crossing runs (worst point, flat stretch ends)."""
    new: set[int] = set()
    if not cross:
        return new
    s_star, _, s_a, s_b = (np.asarray(x, dtype=float) for x in zip(*cross))
    ia = np.searchsorted(gs, s_a).tolist()
    ib = np.searchsorted(gs, s_b).tolist()
    ks = np.searchsorted(gs, s_star)
    n = len(gv)
    ks = np.minimum(np.maximum(ks, 1), n - 1)
    # the nearer of the two grid points around each worst point
    ks = np.where(np.abs(gs[ks] - s_star) < np.abs(gs[ks - 1] - s_star), ks, ks - 1).tolist()
    for a, b, k in zip(ia, ib, ks):
        if stride and b - a > 2:
            # long runs: also every few grid points inside (a staircase that follows the bound)
            step = max(1, (b - a) // RUN_CORNERS)
            new |= set(range(a, b, step)) - corner_set
        # extend over a flat stretch of the bound
        lim = float(gv[k]) * (1.0 + 1e-3)
        new |= {k, _flat_end(gv, k, lim, -1), _flat_end(gv, k, lim, 1)} - corner_set
    return new


def _flat_end(gv: np.ndarray, k: int, lim: float, step: int, chunk: int = 64) -> int:
    """The last index from ``k`` in direction ``step`` (±1) before the bound rises above
    ``lim`` (or the grid ends), looked at ``chunk`` points at a time."""
    n = len(gv)
    i = k
    for _ in range(8):  # most stretches are short: a few scalar steps first
        j = i + step
        if j < 0 or j >= n or not gv[j] <= lim:
            return i
        i = j
    while True:
        if step < 0:
            lo = max(i - chunk, 0)
            above = np.flatnonzero(~(gv[lo:i] <= lim))
            if len(above):
                return lo + int(above[-1]) + 1
            if lo == 0:
                return 0
            i = lo
        else:
            hi = min(i + 1 + chunk, n)
            above = np.flatnonzero(~(gv[i + 1 : hi] <= lim))
            if len(above):
                return i + int(above[0])
            if hi == n:
                return n - 1
            i = hi - 1


# the kernels and helpers by the names the others call them by: numba resolves a called kernel
# in the module's globals, where _fused binds the compiled versions (until then: the Python
# functions)
_nb_tdist = _tdist
_nb_scan_step = _scan_step
_nb_bisect = _bisect
_nb_stable_order = _stable_order
_nb_span_slots = _span_slots
_nb_scan = _scan_kernel
_nb_peaks = _peak_kernel
_nb_spans = _spans_kernel
_nb_probe = _probe_kernel
_nb_invert = _invert_pieces
_nb_peak_path = _peak_path
_nb_plan = _plan_kernel
_nb_cross = _cross_kernel
_nb_limit = _limit_kernel
_nb_stair = _stair_kernel
_nb_plan_step = _plan_step
_nb_loop = _loop_kernel
_nb_room_limits = _room_limits
_nb_interp1 = _interp1
_nb_bell_time = _bell_time
_nb_bell_pieces = _bell_pieces
_nb_gentle = _gentle_kernel
_nb_room = _room_kernel
_KERNELS = {
    "_nb_tdist": _tdist,
    "_nb_scan_step": _scan_step,
    "_nb_bisect": _bisect,
    "_nb_stable_order": _stable_order,
    "_nb_span_slots": _span_slots,
    "_nb_scan": _scan_kernel,
    "_nb_peaks": _peak_kernel,
    "_nb_spans": _spans_kernel,
    "_nb_probe": _probe_kernel,
    "_nb_invert": _invert_pieces,
    "_nb_peak_path": _peak_path,
    "_nb_plan": _plan_kernel,
    "_nb_cross": _cross_kernel,
    "_nb_limit": _limit_kernel,
    "_nb_stair": _stair_kernel,
    "_nb_plan_step": _plan_step,
    "_nb_loop": _loop_kernel,
    "_nb_room_limits": _room_limits,
    "_nb_interp1": _interp1,
    "_nb_bell_time": _bell_time,
    "_nb_bell_pieces": _bell_pieces,
    "_nb_gentle": _gentle_kernel,
    "_nb_room": _room_kernel,
}
_FUSED: dict[str, Any] = {}
_objmode: Any = None  # numba.objmode, bound by _fused (the compiled loop calls span limits)
_NO_PLAN = (  # _plan_kernel's `prev` when there is no last plan
    np.zeros((0, 8)),
    np.zeros((0, 65)),
    np.zeros((0, 65), dtype=np.bool_),
    np.zeros(0, dtype=np.bool_),
    np.zeros((0, 3)),
    np.zeros((0, 45)),
    np.zeros(1, dtype=np.bool_),
)
_NO_ROOM = (  # _loop_kernel's `room` without axis_room's span limits (not read)
    np.zeros(0, dtype=np.int64),
    *(np.zeros(0) for _ in range(5)),
    *(np.zeros((0, 3)) for _ in range(4)),
    np.zeros(0),
    np.zeros(0),
    np.zeros(4),
    False,
    np.zeros((2, 0), dtype=np.int64),
    np.zeros((2, 0)),
    np.zeros((2, 0)),
)
_FUSED_LOCK = threading.Lock()  # the planner thread and a test may compile at once


def _fused(name: str) -> Any:
    """The numba-compiled kernel ``name`` (e.g. "_plan_kernel"; ``cache=True``, compiled on
    its first call). All kernels are bound to their ``_nb_*`` names at once, so that a kernel
    called from others and from Python is compiled once."""
    if not _FUSED:
        with _FUSED_LOCK:
            if not _FUSED:
                from numba import njit, objmode

                globals()["_objmode"] = objmode
                # (_plan_step calls the Python span limits in object mode: it holds the GIL)
                compiled = {
                    h: njit(cache=True, nogil=h != "_nb_plan_step", error_model="numpy")(f)
                    for h, f in _KERNELS.items()
                }
                globals().update(compiled)
                _FUSED.update({f.__name__: compiled[h] for h, f in _KERNELS.items()})
    return _FUSED[name]
