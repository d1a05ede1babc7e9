"""Discretize a Path (or a window of it) for planning: geometry and pointwise feed bounds on a grid.

The grid is in global arc length s. Each segment gets as many points as its geometry needs: lines
two, arcs one per 0.04 rad, NURBS at least ``min_points`` and then bisected wherever the turn
angle or the relative change of the pointwise speed bound between neighbours is too large, so the
bounds hold between grid points too. Derivatives with respect to s come from the curve's own
derivatives by the chain rule:

    C_s = C'/σ,  C_ss = C''/σ² − C'σ'/σ⁴,  C_sss = C'''/σ³ − 3C''σ'/σ⁵ + C'(3σ'² − σσ'')/σ⁷ …

(σ = ‖C'‖, computed below in an equivalent form). Pointwise bounds on the feed v (mm/s):
programmed feed, chord error κv² ≤ η_c·8δ/T², axis jerk |C_sss,k|·v³ ≤ η_j·J_k (the v³ terms of
the axis jerk: docs/architecture.md, planning notes), corner and curvature-jump caps at junctions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cnc_emu.config import MachineConfig
from cnc_emu.geometry import Arc, Line, Nurbs, Path
from cnc_emu.geometry.curves import s_derivatives
from cnc_emu.planning import jit

CHORD_SAFETY = 0.95  # η_c: share of μ = 8δ/T² the bound may use
JERK_SHARE = 0.45  # η_j: share of the axis jerk for the v³ geometric terms
TURN_STEP = 0.04  # [rad] max tangent turn between neighbouring grid points
BOUND_STEP = 0.03  # max relative change of the pointwise bound between neighbours
MAX_POINTS_PER_SEGMENT = 40000
BLEND_POINTS = 12  # initial points on a corner blend or a fitted spline (then refined)
LINE_POINTS = 9  # a line's bound is exact with few points (v² piecewise linear in s)
STEP_JERK_SHARE = 0.05  # share of the axis jerk a junction's setpoint step may take: a bell
# starts and ends at a junction with up to 0.95 of it (EXACT_SHARE), and the step's jerk spike
# adds to that in the same period (0.5 put tort.ngc's setpoints at 1.08× the z jerk limit)


@dataclass(frozen=True, slots=True)
class PathGrid:
    """Geometry and pointwise bounds at the grid points of a window of a path."""

    s: np.ndarray  # [mm] (L,) global arc length, strictly increasing
    seg: np.ndarray  # (L,) segment index (at a junction: the following segment)
    u: np.ndarray  # (L,) curve parameter
    t1: np.ndarray  # (L, 3) C_s (unit tangent)
    t2: np.ndarray  # (L, 3) C_ss (curvature vector κN) [1/mm]
    t3: np.ndarray  # (L, 3) C_sss [1/mm²]
    vmax: np.ndarray  # [mm/s] (L,) pointwise feed bound (all of the above)
    v_feed: np.ndarray  # [mm/s] (L,) programmed feed only
    first_segment: int
    last_segment: int  # inclusive

    @property
    def size(self) -> int:
        return len(self.s)

    @property
    def kappa(self) -> np.ndarray:
        return np.linalg.norm(self.t2, axis=1)


def _axis_limits(machine: MachineConfig, attr: str) -> np.ndarray:
    return np.asarray(machine.axis_array(attr), dtype=float)


def _point_bound(
    c2, c3, feed, machine: MachineConfig, limits: bool = True, geo_jerk: float = JERK_SHARE
) -> np.ndarray:
    """Pointwise feed bound from feed, chord error and the v³ axis-jerk terms."""
    if not limits:
        return np.array(np.broadcast_to(np.asarray(feed, dtype=float), (len(c2),)))
    mu = CHORD_SAFETY * 8.0 * machine.chord_tolerance / machine.period**2
    kap = np.linalg.norm(c2, axis=1)
    with np.errstate(divide="ignore"):
        v_chord = np.where(kap > 1e-300, np.sqrt(mu / kap), np.inf)
        jl = _axis_limits(machine, "max_jerk")
        r = np.max(np.abs(c3) / jl, axis=1)
        v_jerk = np.where(r > 1e-300, np.cbrt(geo_jerk / r), np.inf)
    return np.minimum(np.minimum(feed, v_chord), v_jerk)


def _initial_params(curve, min_points: int) -> tuple[np.ndarray, bool]:
    """A segment's first grid parameters, and whether they are refined (not for lines, arcs)."""
    u0, u1 = curve.interval
    if isinstance(curve, Line):
        return np.linspace(u0, u1, LINE_POINTS), False
    if isinstance(curve, Arc):
        ang = curve.length * float(curve.curvature(u0)[0])
        n = max(3, int(math.ceil(ang / TURN_STEP)) + 1)
        return np.linspace(u0, u1, n), False
    if (
        not isinstance(curve, Nurbs)
        or getattr(curve, "fitted", False)
        or getattr(curve, "blend", False)
    ):
        # corner blends and fitted splines: short smooth pieces, refined below where needed
        min_points = BLEND_POINTS
    edges = np.unique(np.concatenate(([u0], curve.breakpoints(), [u1])))
    per = max(4, int(math.ceil(min_points / max(1, len(edges) - 1))))
    return np.unique(_spans_linspace(edges, per + 1)), True


def _spans_linspace(edges: np.ndarray, num: int) -> np.ndarray:
    """``np.linspace(edges[i], edges[i + 1], num)`` for every i, as rows (the same values: one
    array call does linspace's arithmetic per row, unless a step is zero)."""
    lo, hi = edges[:-1], edges[1:]
    step = (hi - lo) / (num - 1)
    if len(lo) == 0 or np.any(step == 0.0):
        return np.array([np.linspace(a, b, num) for a, b in zip(lo, hi)]).reshape(len(lo), num)
    # np.linspace's own arithmetic: k·step + start, the last point the end itself
    y = np.arange(num, dtype=float)[None, :] * step[:, None] + lo[:, None]
    y[:, -1] = hi
    return y


def _segment_params(
    curve, feed: float, machine: MachineConfig, min_points: int, geo_jerk: float = JERK_SHARE
) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """Parameters of a segment's grid points and, for curves refined here, the curve's
    derivatives there (C and its first three, each (len(u), 3); None for lines and arcs)."""
    return _segments_params([curve], [feed], machine, min_points, geo_jerk)[0]


def _refine_start(curves: list, feeds: list, min_points: int) -> tuple[list, tuple | None]:
    """The refinement's start: each curve's initial parameters (``out``, the result where no
    curve refines), and for those that refine (None if none does) their indices, parameters,
    the point-to-curve map, the points' parameters and derivatives, and their feeds."""
    out: list[tuple[np.ndarray, list[np.ndarray] | None]] = []
    us, ds, ids = [], [], []
    for i, c in enumerate(curves):
        u, refine = _initial_params(c, min_points)
        out.append((u, None))
        if refine:
            us.append(u)
            ds.append(c.derivatives(u, 3))
            ids.append(i)
    if not ids:
        return out, None
    sid = np.repeat(np.arange(len(ids)), [len(u) for u in us])
    d = [np.concatenate([x[k] for x in ds]) for k in range(4)]
    seg_feed = np.asarray([feeds[i] for i in ids], dtype=float)
    return out, (ids, us, sid, np.concatenate(us), d, seg_feed)


def _mid_derivatives(curves: list, ids: list, mids: np.ndarray, msid: np.ndarray) -> list:
    """Position and three derivatives at the midpoints ``mids`` (grouped by their refining curve
    ``msid``, in order), each curve's in one call, concatenated."""
    cuts = np.flatnonzero(np.diff(msid)) + 1
    parts = [
        curves[ids[int(msid[lo])]].derivatives(mids[lo:hi], 3)
        for lo, hi in zip(np.concatenate(([0], cuts)), np.concatenate((cuts, [len(mids)])))
    ]
    return [np.concatenate([x[k] for x in parts]) for k in range(4)]


def _segments_params(
    curves: list,
    feeds: list[float],
    machine: MachineConfig,
    min_points: int,
    geo_jerk: float = JERK_SHARE,
) -> list[tuple[np.ndarray, list[np.ndarray] | None]]:
    """:func:`_segment_params` of many segments at once: curves are bisected wherever the
    tangent turns by more than ``TURN_STEP`` or the pointwise bound changes by more than
    ``BOUND_STEP`` between neighbours, up to 14 rounds; each round evaluates the new midpoints
    only, every segment's in one batch (the same points and values as one segment at a time).

    Only the pairs a round made (the halves of the pairs it split, and the pairs whose midpoint
    it dropped) are tested in the next: the other pairs of neighbours passed before and are the
    same. The points are put in order once at the end (the same grid, pair tests and batches as
    :func:`_segments_params_reference`, which tests every pair in every round)."""
    out, start = _refine_start(curves, feeds, min_points)
    if start is None:
        return out
    ids, us, sid, u, d, seg_feed = start
    n_seg = len(ids)

    def bounds(dd: list[np.ndarray], sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # κ and log(max(bound, 1e-9)) of the points (the pair test's values)
        return _chain(dd, seg_feed[sel], machine, True, geo_jerk)[3::2]

    kap, lv = bounds(d, sid)
    count = np.bincount(sid, minlength=n_seg)
    # the pairs to test, in grid order: their ends' parameter, segment, point and the values
    # the test needs (first every pair of neighbours in a segment)
    inner = np.flatnonzero(sid[1:] == sid[:-1])
    lo, hi = inner, inner + 1
    pu = (u[lo], u[hi])
    psid = sid[lo]
    pc = (d[0][lo], d[0][hi])
    pk = (kap[lo], kap[hi])
    pl = (lv[lo], lv[hi])
    chunks = [(u, sid, d)]  # the points: the first ones, then each round's midpoints
    for _ in range(14):
        ds_ = np.linalg.norm(pc[1] - pc[0], axis=1)
        turn = 0.5 * (pk[1] + pk[0]) * ds_
        rel = np.abs(pl[1] - pl[0])
        bad = (turn > TURN_STEP) | (rel > BOUND_STEP)
        # pairs of segments not yet above the point limit (the others are not split again:
        # their segments' counts only grow)
        bad &= (count <= MAX_POINTS_PER_SEGMENT)[psid]
        pair = np.flatnonzero(bad)
        if len(pair) == 0:
            break
        mids = 0.5 * (pu[0][pair] + pu[1][pair])
        msid = psid[pair]
        dm = _mid_derivatives(curves, ids, mids, msid)
        kap_m, lv_m = bounds(dm, msid)
        # a midpoint equal to an end of its pair (adjacent floats) is dropped: the pair stays
        # (and is split again in the next round, as the reference does)
        ok = (mids != pu[0][pair]) & (mids != pu[1][pair])
        new = np.flatnonzero(ok)
        chunks.append((mids[new], msid[new], [x[new] for x in dm]))
        count = count + np.bincount(msid[new], minlength=n_seg)
        # the next round's pairs, in order: (left, mid) and (mid, right) of each split pair,
        # the pair itself where its midpoint was dropped
        reps = np.where(ok, 2, 1)
        at = np.cumsum(reps) - reps  # each split pair's first new pair
        first = np.repeat(pair, reps)
        second = np.zeros(len(first), dtype=bool)
        second[at[new] + 1] = True
        left = ~second  # the pairs that start at the old left end
        right = np.zeros(len(first), dtype=bool)  # the pairs that end at the old right end
        right[at[new] + 1] = True
        right[at[~ok]] = True
        mid_of = np.repeat(np.arange(len(pair)), reps)  # the split pair each new pair is from
        how = (first, mid_of, left, right)
        pu = _pair_ends(pu, mids, how)
        pc = _pair_ends(pc, dm[0], how)
        pk = _pair_ends(pk, kap_m, how)
        pl = _pair_ends(pl, lv_m, how)
        psid = psid[first]
    # every point, in the grid order (by segment, then parameter: the midpoints lie strictly
    # inside their pairs)
    u = np.concatenate([c[0] for c in chunks])
    sid = np.concatenate([c[1] for c in chunks])
    order = np.lexsort((u, sid))
    u, sid = u[order], sid[order]
    d = [np.concatenate([c[2][k] for c in chunks])[order] for k in range(4)]
    edges = np.concatenate(([0], np.cumsum(np.bincount(sid, minlength=n_seg))))
    for k, i in enumerate(ids):
        lo_k, hi_k = edges[k], edges[k + 1]
        out[i] = (u[lo_k:hi_k], [x[lo_k:hi_k] for x in d])
    return out


def _pair_ends(
    old: tuple[np.ndarray, np.ndarray], mid: np.ndarray, how: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """A value at both ends of the next round's pairs (:func:`_segments_params`): from the
    ends of the pair each comes from (``old``, indexed by ``first``) or from its midpoint
    (``mid``, indexed by ``mid_of``); ``left``/``right``: the pairs that keep the old end."""
    first, mid_of, left, right = how
    two = old[0].ndim == 2
    a = np.where(left[:, None] if two else left, old[0][first], mid[mid_of])
    b = np.where(right[:, None] if two else right, old[1][first], mid[mid_of])
    return a, b


def _chain(
    d: list[np.ndarray], feed: np.ndarray, machine: MachineConfig, limits: bool, geo_jerk: float
) -> tuple[np.ndarray, ...]:
    """(C_s, C_ss, C_sss, κ, bound, log(max(bound, 1e-9))) at points with the curve derivatives
    ``d`` (C and its first three): :func:`s_derivatives` and :func:`_point_bound` in one numba
    kernel (:func:`_chain_kernel`, the same float operations) or in numpy (its reference)."""
    mu = CHORD_SAFETY * 8.0 * machine.chord_tolerance / machine.period**2
    jl = _axis_limits(machine, "max_jerk")
    if jit.HAVE_NUMBA and d[1].ndim == 2 and d[1].shape[1] == 3 and len(jl) == 3:
        c = np.ascontiguousarray
        args = (c(d[1], dtype=float), c(d[2], dtype=float), c(d[3], dtype=float))
        feed = c(np.broadcast_to(np.asarray(feed, dtype=float), (len(d[1]),)))
        return _CHAIN(*args, feed, float(mu), c(jl), float(geo_jerk), bool(limits))
    c1, c2, c3 = s_derivatives(d)
    kap = np.linalg.norm(c2, axis=1)
    vb = _point_bound(c2, c3, feed, machine, limits, geo_jerk)
    return c1, c2, c3, kap, vb, np.log(np.maximum(vb, 1e-9))


def _chain_kernel(d1, d2, d3, feed, mu, jl, geo_jerk, limits):  # numba kernel of _chain
    n = d1.shape[0]
    c1 = np.empty((n, 3))
    c2 = np.empty((n, 3))
    c3 = np.empty((n, 3))
    kap = np.empty(n)
    vb = np.empty(n)
    lv = np.empty(n)
    for i in range(n):
        # s_derivatives (numpy's sums over the 3 axes run left to right)
        x1, y1, z1 = d1[i, 0], d1[i, 1], d1[i, 2]
        x2, y2, z2 = d2[i, 0], d2[i, 1], d2[i, 2]
        x3, y3, z3 = d3[i, 0], d3[i, 1], d3[i, 2]
        sig = np.sqrt((x1 * x1 + y1 * y1) + z1 * z1)
        sig = max(sig, 1e-300)
        us = 1.0 / sig
        sp = ((x1 * x2 + y1 * y2) + z1 * z2) / sig
        spp = (((x2 * x2 + y2 * y2) + z2 * z2) + ((x1 * x3 + y1 * y3) + z1 * z3)) / sig
        spp = spp - sp * sp / sig
        uss = -sp / sig**3.0
        usss = us * (-spp / sig**3.0 + 3.0 * sp * sp / sig**4.0)
        u2 = us * us
        u3 = us**3.0
        uu = us * uss
        c1[i, 0], c1[i, 1], c1[i, 2] = x1 * us, y1 * us, z1 * us
        c2x, c2y, c2z = x2 * u2 + x1 * uss, y2 * u2 + y1 * uss, z2 * u2 + z1 * uss
        c3x = (x3 * u3 + 3.0 * x2 * uu) + x1 * usss
        c3y = (y3 * u3 + 3.0 * y2 * uu) + y1 * usss
        c3z = (z3 * u3 + 3.0 * z2 * uu) + z1 * usss
        c2[i, 0], c2[i, 1], c2[i, 2] = c2x, c2y, c2z
        c3[i, 0], c3[i, 1], c3[i, 2] = c3x, c3y, c3z
        # _point_bound
        k = np.sqrt((c2x * c2x + c2y * c2y) + c2z * c2z)
        kap[i] = k
        if limits:
            v_chord = np.sqrt(mu / k) if k > 1e-300 else np.inf
            r = max(max(abs(c3x) / jl[0], abs(c3y) / jl[1]), abs(c3z) / jl[2])
            v_jerk = np.cbrt(geo_jerk / r) if r > 1e-300 else np.inf
            b = min(min(feed[i], v_chord), v_jerk)
        else:
            b = feed[i]
        vb[i] = b
        lv[i] = np.log(max(b, 1e-9))
    return c1, c2, c3, kap, vb, lv


_CHAIN = jit.lazy_njit(_chain_kernel)


def _segments_params_reference(
    curves: list,
    feeds: list[float],
    machine: MachineConfig,
    min_points: int,
    geo_jerk: float = JERK_SHARE,
) -> list[tuple[np.ndarray, list[np.ndarray] | None]]:
    """:func:`_segments_params` testing every pair of neighbours in every round (the reference
    of its pair queue, kept for the tests: the same points and values)."""
    out, start = _refine_start(curves, feeds, min_points)
    if start is None:
        return out
    ids, us, sid, u, d, seg_feed = start
    n_seg = len(ids)

    def bounds(dd: list[np.ndarray], sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c2, c3 = s_derivatives(dd)[1:]
        kap = np.linalg.norm(c2, axis=1)
        return kap, _point_bound(c2, c3, seg_feed[sel], machine, True, geo_jerk)

    kap, vb = bounds(d, sid)
    for _ in range(14):
        ds_ = np.linalg.norm(np.diff(d[0], axis=0), axis=1)
        turn = 0.5 * (kap[1:] + kap[:-1]) * ds_
        rel = np.abs(np.diff(np.log(np.maximum(vb, 1e-9))))
        bad = (turn > TURN_STEP) | (rel > BOUND_STEP)
        # pairs inside one segment, of segments not yet above the point limit
        count = np.bincount(sid, minlength=n_seg)
        bad &= (sid[1:] == sid[:-1]) & (count <= MAX_POINTS_PER_SEGMENT)[sid[:-1]]
        pair = np.flatnonzero(bad)
        if len(pair) == 0:
            break
        mids = 0.5 * (u[pair] + u[pair + 1])
        msid = sid[pair]
        dm = _mid_derivatives(curves, ids, mids, msid)
        kap_m, vb_m = bounds(dm, msid)
        # insert each midpoint after its pair's first point (u is sorted within a segment and
        # the segments in order, so this is the merge by (segment, u)); a midpoint equal to an
        # end of its pair (adjacent floats) is dropped: the point there before is kept
        new = np.flatnonzero((mids != u[pair]) & (mids != u[pair + 1]))
        at = pair[new] + 1 + np.arange(len(new))
        is_mid = np.zeros(len(u) + len(new), dtype=bool)
        is_mid[at] = True
        pos = (np.flatnonzero(~is_mid), at)  # where the old points and the midpoints go
        u, sid = _insert(u, mids[new], pos), _insert(sid, msid[new], pos)
        d = [_insert(x, y[new], pos) for x, y in zip(d, dm)]
        kap, vb = _insert(kap, kap_m[new], pos), _insert(vb, vb_m[new], pos)
    edges = np.concatenate(([0], np.cumsum(np.bincount(sid, minlength=n_seg))))
    for k, i in enumerate(ids):
        lo, hi = edges[k], edges[k + 1]
        out[i] = (u[lo:hi], [x[lo:hi] for x in d])
    return out


def _insert(old: np.ndarray, add: np.ndarray, pos: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The rows of ``old`` at ``pos[0]`` and those of ``add`` at ``pos[1]`` (together every
    position once)."""
    out = np.empty((len(old) + len(add),) + old.shape[1:], dtype=old.dtype)
    out[pos[0]] = old
    out[pos[1]] = add
    return out


def corner_speed(
    t_in: np.ndarray,
    t_out: np.ndarray,
    tolerance: float,
    machine: MachineConfig,
    jerk: bool = True,
) -> float:
    """Junction feed at a non-tangent corner (no blend geometry is inserted).

    Three caps: the deviation ``tolerance`` with the axis acceleration (the speed at which a blend
    arc within the tolerance would be taken, junction-deviation style), and the step the setpoints
    make at the corner: the velocity of axis k jumps by v·|Δt_k| within about one period, so
    v·|Δt_k| ≤ A_k·T/2 and v·|Δt_k| ≤ η·J_k·T² (η = ``STEP_JERK_SHARE``: the bells either side
    have a = 0 at the corner but may use the rest of the jerk there).
    """
    cos_t = float(np.clip(np.dot(t_in, t_out), -1.0, 1.0))
    theta = math.acos(cos_t)
    if theta >= math.pi * 0.999:
        return 0.0
    a_min = float(np.min(_axis_limits(machine, "max_accel")))
    sin_h = math.sin(0.5 * (math.pi - theta))  # sin of half the interior angle
    r_blend = tolerance * sin_h / max(1.0 - sin_h, 1e-12)
    v_tol = math.sqrt(a_min * r_blend)
    dt = np.abs(t_out - t_in)
    al = _axis_limits(machine, "max_accel")
    jl = _axis_limits(machine, "max_jerk")
    with np.errstate(divide="ignore"):
        v_a = float(np.min(np.where(dt > 1e-15, 0.5 * al * machine.period / dt, np.inf)))
        v_j = STEP_JERK_SHARE * jl * machine.period**2
        v_j = float(np.min(np.where(dt > 1e-15, v_j / dt, np.inf)))
    return max(0.0, min(v_tol, v_a, v_j if jerk else np.inf))


def curvature_jump_speeds(
    c2_in: np.ndarray, c2_out: np.ndarray, machine: MachineConfig
) -> np.ndarray:
    """:func:`curvature_jump_speed` of many junctions at once (rows of ``c2_in``, ``c2_out``)."""
    dk = np.abs(c2_out - c2_in)
    jl = _axis_limits(machine, "max_jerk")
    with np.errstate(divide="ignore"):
        v2 = np.where(dk > 1e-12, STEP_JERK_SHARE * jl * machine.period / dk, np.inf)
    return np.sqrt(np.min(v2, axis=1))


def curvature_jump_speed(c2_in: np.ndarray, c2_out: np.ndarray, machine: MachineConfig) -> float:
    """Feed cap where the curvature vector jumps (tangent join line→arc, degree-2 knots).

    The axis acceleration then steps by v²·|ΔC_ss,k| within about a period, an axis jerk of about
    v²·|ΔC_ss,k|/T: keep it within ``STEP_JERK_SHARE`` of the axis jerk limit (the bells either
    side may use the rest).
    """
    dk = np.abs(c2_out - c2_in)
    jl = _axis_limits(machine, "max_jerk")
    with np.errstate(divide="ignore"):
        v2 = np.where(dk > 1e-12, STEP_JERK_SHARE * jl * machine.period / dk, np.inf)
    return float(np.sqrt(np.min(v2)))


def build_grid(
    path: Path,
    machine: MachineConfig,
    first: int,
    last: int,
    min_points: int = 252,
    limits: bool = True,
    geo_jerk: float = JERK_SHARE,
) -> PathGrid:
    """The grid over segments ``first..last`` (inclusive) of ``path``.

    ``limits=False``: the feed bound is the programmed feed and the stops only (no chord error,
    no jerk terms; corners capped by the acceleration step alone), for planners without them.
    """
    ss, segs, us, t1s, t2s, t3s, vbs, vfs = [], [], [], [], [], [], [], []
    caps: list[tuple[int, float]] = []  # (grid index, feed cap)
    # curvature-jump caps, computed after the loop: the curve's derivatives left of each jump,
    # right of it (None: a tangent junction, whose right side is in tangent_c2) and the grid
    # indices they cap
    jump_l: list[list[np.ndarray]] = []
    jump_r: list[list[np.ndarray]] = []
    jump_at: list[np.ndarray] = []
    # tangent junctions: the grid index capped, and the rows of c_all either side
    tangent_at: list[int] = []
    tangent_in: list[int] = []
    tangent_out: list[int] = []
    n_total = 0
    segments = [path.segments[i] for i in range(first, last + 1)]
    params = _segments_params(
        [g.curve for g in segments], [g.feed for g in segments], machine, min_points, geo_jerk
    )
    # the chain rule and the pointwise bounds of all segments at once
    dd = [d if d is not None else g.curve.derivatives(u, 3) for g, (u, d) in zip(segments, params)]
    sizes = [len(u) for u, _ in params]
    feeds = np.repeat([g.feed for g in segments], sizes)
    cat = [np.concatenate([x[k] for x in dd]) for k in range(4)]
    *c_all, _, vb_all, _ = _chain(cat, feeds, machine, limits, geo_jerk)
    at = np.concatenate(([0], np.cumsum(sizes)))
    for i in range(first, last + 1):
        seg = path.segments[i]
        c = seg.curve
        u = params[i - first][0]
        lo, hi = at[i - first], at[i - first + 1]
        c1, c2, c3 = (x[lo:hi] for x in c_all)
        s_loc = c.arc_length_table(u)
        s_loc = s_loc * (c.length / max(s_loc[-1], 1e-300))
        feed = np.full(len(u), seg.feed)
        vb = vb_all[lo:hi].copy()
        # curvature jumps at inner breakpoints (their caps below, all at once)
        ub = np.asarray(c.breakpoints(), dtype=float) if limits else np.zeros(0)
        if len(ub):
            eps = 1e-9
            jump_l.append(c.derivatives(ub - eps, 3))
            jump_r.append(c.derivatives(ub + eps, 3))
            # the nearest grid point (the first of two equally near ones)
            k = np.clip(np.searchsorted(u, ub), 1, len(u) - 1)
            k = np.where(np.abs(u[k - 1] - ub) <= np.abs(u[k] - ub), k - 1, k)
            jump_at.append(n_total + k)
        if i > first:
            # the junction point: keep the following segment's geometry, merge the bounds
            j = path.junctions[i - 1]
            prev_vb, prev_feed = vbs[-1][-1], vfs[-1][-1]
            for arr in (ss, segs, us, t1s, t2s, t3s, vbs, vfs):
                arr[-1] = arr[-1][:-1]
            n_total -= 1
            vb[0] = min(vb[0], prev_vb)
            feed[0] = min(feed[0], prev_feed)
            cap: float | None
            if j.stop:
                cap = 0.0
            elif j.tangent and not limits:
                cap = np.inf
            elif j.tangent:
                # the curvature jump across the junction (with the breakpoints' caps below):
                # C_ss at the previous segment's last point (its end, u1) and at this one's first
                tangent_at.append(n_total)
                tangent_in.append(lo - 1)
                tangent_out.append(lo)
                cap = None
            else:
                prev = path.segments[i - 1]
                tol = prev.blend_tolerance
                tol = machine.corner_tolerance if tol is None else tol
                t_in = prev.curve.end_tangent()
                cap = corner_speed(t_in, c1[0], tol, machine, jerk=limits)
            if cap is not None:
                caps.append((n_total, cap))
        ss.append(path.s_start[i] + s_loc)
        segs.append(np.full(len(u), i))
        us.append(u)
        t1s.append(c1)
        t2s.append(c2)
        t3s.append(c3)
        vbs.append(vb)
        vfs.append(feed)
        n_total += len(u)
    s = np.concatenate(ss)
    vmax = np.concatenate(vbs)
    for k, cap in caps:
        vmax[k] = min(vmax[k], cap)
    # the curvature-jump caps: C_ss either side of every breakpoint in one chain rule (row by
    # row: the same values as one at a time), of every tangent junction from c_all
    lefts, rights, ats = [], [], []
    if jump_at:
        lefts.append(s_derivatives([np.concatenate([d[q] for d in jump_l]) for q in range(4)])[1])
        rights.append(s_derivatives([np.concatenate([d[q] for d in jump_r]) for q in range(4)])[1])
        ats.append(np.concatenate(jump_at))
    if tangent_at:
        lefts.append(c_all[1][tangent_in])
        rights.append(c_all[1][tangent_out])
        ats.append(np.asarray(tangent_at))
    if ats:
        speeds = curvature_jump_speeds(np.concatenate(lefts), np.concatenate(rights), machine)
        for kk, cap in zip(np.concatenate(ats).tolist(), speeds.tolist()):
            vmax[kk] = min(vmax[kk], cap)
    # enforce strict increase (tiny NURBS spans can collapse numerically)
    keep = np.concatenate(([True], np.diff(s) > 1e-12))
    return PathGrid(
        s=s[keep],
        seg=np.concatenate(segs)[keep],
        u=np.concatenate(us)[keep],
        t1=np.concatenate(t1s)[keep],
        t2=np.concatenate(t2s)[keep],
        t3=np.concatenate(t3s)[keep],
        vmax=vmax[keep],
        v_feed=np.concatenate(vfs)[keep],
        first_segment=first,
        last_segment=last,
    )


def refine_grid(
    path: Path,
    machine: MachineConfig,
    grid: PathGrid,
    split: np.ndarray,
    grading: np.ndarray | None = None,
    geo_jerk: float = JERK_SHARE,
) -> PathGrid:
    """Split interval i into ``split[i]`` parameter steps (bounds re-evaluated).

    ``grading[i]``: 0 equal steps, +1 steps growing quadratically away from the left end, −1
    away from the right end (a feed ramp from rest goes like sqrt(s): equal feed steps).

    The new points are interior points of one segment (an interval ending at a junction point
    belongs to the segment before it), so they carry no junction cap.
    """
    counts = np.asarray(split, dtype=int)
    idx = np.flatnonzero(counts > 1)
    if len(idx) == 0:
        return grid
    seg_i = grid.seg[idx]
    seg_r = grid.seg[idx + 1]
    u_li = grid.u[idx]
    # an interval that ends at a junction point ends at its own segment's end parameter
    u_ri = grid.u[idx + 1].copy()
    cross = seg_i != seg_r
    if np.any(cross):
        ks = seg_i[cross]
        uk = np.unique(ks)
        ends = np.array([path.segments[int(k)].curve.interval[1] for k in uk], dtype=float)
        u_ri[cross] = ends[np.searchsorted(uk, ks)]
    reps = counts[idx] - 1
    grade = np.zeros(len(counts), dtype=int) if grading is None else np.asarray(grading)
    # the fractions k / (r + 1), k = 1..r, of each interval (graded: f², 1 − (1 − f)²)
    start = np.repeat(np.cumsum(reps) - reps, reps)
    f = (np.arange(int(np.sum(reps))) - start + 1) / np.repeat(reps + 1, reps)
    g = np.repeat(grade[idx], reps)
    frac = np.where(g > 0, f * f, np.where(g < 0, 1.0 - (1.0 - f) ** 2, f))
    seg_l = np.repeat(seg_i, reps)
    u_l = np.repeat(u_li, reps)
    u_m = u_l + frac * (np.repeat(u_ri, reps) - u_l)
    new = {k: [] for k in ("s", "seg", "u", "t1", "t2", "t3", "vmax", "v_feed")}
    uniq = np.unique(seg_l)
    lines = [int(k) for k in uniq if isinstance(path.segments[int(k)].curve, Line)]
    if lines:
        # lines, all at once: u is the arc length, C_s the direction, no curvature (the bound is
        # the programmed feed)
        keys = np.asarray(lines)
        sel = np.isin(seg_l, keys)
        ix = np.searchsorted(keys, seg_l[sel])
        direction = np.array([path.segments[k].curve.direction for k in lines])
        feed = np.array([path.segments[k].feed for k in lines])
        um = u_m[sel]
        new["s"].append(path.s_start[seg_l[sel]] + um)
        new["seg"].append(seg_l[sel])
        new["u"].append(um)
        new["t1"].append(direction[ix])
        new["t2"].append(np.zeros((len(um), 3)))
        new["t3"].append(np.zeros((len(um), 3)))
        new["vmax"].append(feed[ix])
        new["v_feed"].append(feed[ix])
    # arc length of each new point from the one before it in its interval (the first from the
    # interval's left grid point): short integrals, not from the curve's start
    first_new = np.cumsum(reps) - reps
    u_prev = np.concatenate(([0.0], u_m[:-1]))
    u_prev[first_new] = u_li
    s_left = np.repeat(grid.s[idx], reps)
    group_all = np.repeat(np.arange(len(reps)), reps)
    # seg_l is sorted where the grid's segments are in order (always, from build_grid): each
    # segment's new points are one slice then, not a mask over all of them
    in_order = bool(np.all(np.diff(seg_l) >= 0))
    bounds = np.searchsorted(seg_l, uniq, side="left"), np.searchsorted(seg_l, uniq, side="right")
    ders: list[list[np.ndarray]] = []  # the curves' derivatives, segment by segment
    for k, lo_k, hi_k in zip(uniq, *bounds):
        seg = path.segments[int(k)]
        c = seg.curve
        if isinstance(c, Line):
            continue
        sel = slice(int(lo_k), int(hi_k)) if in_order else seg_l == k
        um = u_m[sel]
        ders.append(c.derivatives(um, 3))
        step = c.arc_length_between(u_prev[sel], um)
        group = group_all[sel]
        cs = np.cumsum(step)
        starts = np.flatnonzero(np.concatenate(([True], group[1:] != group[:-1])))
        base = np.repeat(cs[starts] - step[starts], np.diff(np.append(starts, len(cs))))
        new["s"].append(s_left[sel] + (cs - base))
        new["seg"].append(np.full(len(um), int(k)))
        new["u"].append(um)
        new["v_feed"].append(np.full(len(um), seg.feed))
    if ders:
        # the chain rule and the bounds of every curve's new points at once (row by row: the
        # same values as segment by segment), after the lines' points as s, seg, u above
        feeds = np.concatenate(new["v_feed"][1 if lines else 0 :])  # the curves' points' feeds
        dd = [np.concatenate([d[q] for d in ders]) for q in range(4)]
        c1, c2, c3, _, vb_new, _ = _chain(dd, feeds, machine, True, geo_jerk)
        new["t1"].append(c1)
        new["t2"].append(c2)
        new["t3"].append(c3)
        new["vmax"].append(vb_new)
    cat = {k: np.concatenate(v) for k, v in new.items()}
    s = np.concatenate((grid.s, cat["s"]))
    order = np.argsort(s, kind="stable")
    s = s[order]
    keep = np.concatenate(([True], np.diff(s) > 1e-12))
    order = order[keep]

    def merge(old: np.ndarray, add: np.ndarray) -> np.ndarray:
        return np.concatenate((old, add))[order]

    return PathGrid(
        s=s[keep],
        seg=merge(grid.seg, cat["seg"]),
        u=merge(grid.u, cat["u"]),
        t1=merge(grid.t1, cat["t1"]),
        t2=merge(grid.t2, cat["t2"]),
        t3=merge(grid.t3, cat["t3"]),
        vmax=merge(grid.vmax, cat["vmax"]),
        v_feed=merge(grid.v_feed, cat["v_feed"]),
        first_segment=grid.first_segment,
        last_segment=grid.last_segment,
    )
