"""Look-ahead engine shared by the bound-based planners (TFSS, SCD).

The path is split at stops (exact stops, dwells, rapid/feed changes): the plan on one side of a
stop does not depend on the other. A stop-to-stop run is planned in windows of whole segments at
least ``window_factor`` stopping distances long, each ending at rest; the part up to the last
corner that lies more than a guard distance (about two stopping distances) before the window end
is committed, and the next window starts there from the committed corner state (feed v, a = 0)
with the previous window's stage-one value. Where the window is longer than the stopping distance
this gives the same profile as planning the run at once, and the first chunk only needs the first
window.

Each window: grid → stage one (bound on the feed, including every axis' ``max_velocity``:
v·|T_k| ≤ V_k) → stage two (JMEI bells) → check of the axis acceleration and jerk implied by the
profile on the grid geometry; where a limit is exceeded the bound is lowered locally and the
window re-planned (``CHECK_ROUNDS`` at most). A window whose check has not converged by then
says so: a :class:`~cnc_emu.errors.PlanningWarning`, ``axis_check_unconverged`` in the stats and
``axis_check_ratio`` in the chunk's stats (the run-time verifier then measures the setpoints).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from cnc_emu.config import MachineConfig
from cnc_emu.errors import InfeasibleError, PlanningWarning
from cnc_emu.geometry import Path
from cnc_emu.planning import jit
from cnc_emu.planning.grid import PathGrid, build_grid, refine_grid
from cnc_emu.planning.jmei import (
    GOLDEN,
    ROOM_LOW,
    ROOM_TRIALS,
    JmeiResult,
    SpanLimits,
    _fused,
    jmei,
    probe_profile,
    relax_staircases,
)
from cnc_emu.planning.jmei import _reachable_peaks as reachable_peaks
from cnc_emu.planning.mttp import traversal_time
from cnc_emu.planning.profile import FeedProfile
from cnc_emu.planning.scurve import transition_distance

ACCEL_SHARE = 0.9  # tangential A used by stage two, share of the smallest axis acceleration
TAN_JERK_SHARE = 0.55  # tangential J used by stage two, share of the smallest axis jerk
GEO_JERK_SHARE = 0.45  # the v³ terms of the axis jerk, bounded in stage one
CHECK_ROUNDS = 8
CHECK_TARGET = 0.97  # axis accel and jerk may use this share of their limits (margin for the
# interpolator: the setpoints follow the profile only to the mapper's accuracy)
REFINE_ROUNDS = 3
RAMP_STEP = 0.02  # max change of the stage-one feed between grid points, share of the top feed
MIN_SPACING = 1e-4  # [mm] refinement stops here
EXACT_SHARE = 0.95  # exact axis-wise bounds (axis_room) use this share of each axis limit
AXIS_VELOCITY_MARGIN = 1e-3  # the tangent turns ≤ 0.04 rad between grid points: |T_k| varies
# by less than this between neighbours beyond the larger of the two


@dataclass(frozen=True, slots=True)
class StageOne:
    """Result of a stage-one bound: feed bound on the grid and its traversal time."""

    v: np.ndarray  # [mm/s] (L,)
    time_s: float  # [s] traversal time of the bound
    solve_time_s: float  # [s]


StageOneFn = Callable[[PathGrid, MachineConfig, float, np.ndarray], StageOne]


@dataclass(slots=True)
class WindowStats:
    corners: int = 0
    corners_merged: int = 0
    corners_added: int = 0
    mttp_time_s: float = 0.0
    stage_one_solve_s: float = 0.0
    check_rounds: int = 0
    windows: int = 0
    grid_points: int = 0
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Shares:
    """How the axis limits are shared between the terms of the axis acceleration and jerk.

    a_axis = κN·v² + T·a_t and j_axis = C_sss·v³ + 3κN·v·a_t + T·j_t: stage two may use
    ``accel`` × the smallest axis acceleration for a_t and ``tan_jerk`` × the smallest axis jerk
    for j_t; stage one bounds the v³ term by ``geo_jerk`` × the axis jerk. What is left is the
    margin for the mixed term, checked along the path by the axis check.
    """

    accel: float = ACCEL_SHARE
    tan_jerk: float = TAN_JERK_SHARE
    geo_jerk: float = GEO_JERK_SHARE
    exact: bool = False  # stage two uses each span's exact axis room (:func:`axis_room`), at
    # least ``accel`` and ``tan_jerk`` (below that, the axis check holds the limits)
    pass_dips: bool = False  # stage two passes the bound's minima it cannot reach instead of
    # stopping to accelerate at them (:func:`cnc_emu.planning.jmei.passed_corners`; scan merge)
    relax: bool = False  # once the axis check passes, staircases under a slowly varying bound
    # become one gentler bell where that is faster and the check still passes (:func:`_polished`)


def axis_jerk_bounded(machine: MachineConfig) -> bool:
    """False with ``[planning] jerk = "tangential"`` (the paper's setting)."""
    return machine.planning.jerk != "tangential"


def geo_jerk_share(machine: MachineConfig, shares: Shares) -> float:
    """Share of the axis jerk for the v³ terms in stage one (∞: not bounded)."""
    return shares.geo_jerk if axis_jerk_bounded(machine) else math.inf


def tangential_limits(machine: MachineConfig, shares: Shares | None = None) -> tuple[float, float]:
    """(A_m, J_m) for stage two: the machine's tangential limits, capped by the axis limits
    (the jerk only with ``jerk = "axis"``; with "tangential" J_m is ``machine.max_jerk``)."""
    sh = shares or Shares()
    a_ax = float(np.min(machine.axis_array("max_accel")))
    j_ax = float(np.min(machine.axis_array("max_jerk")))
    jm = (
        min(machine.max_jerk, sh.tan_jerk * j_ax)
        if axis_jerk_bounded(machine)
        else machine.max_jerk
    )
    return (min(machine.max_accel, sh.accel * a_ax), jm)


def axis_room(
    grid: PathGrid, v: np.ndarray, machine: MachineConfig, shares: Shares | None = None
) -> SpanLimits:
    """Exact axis-wise tangential limits of every span between corners, from the geometry.

    Axis k on the path: a_k = C_ss,k·v² + T_k·a_t and j_k = C_sss,k·v³ + 3C_ss,k·v·a_t + T_k·j_t.
    With v on each grid interval at most the stage-one bound ``v`` (the bells stay below it), the
    peak a bell between the span's corners reaches with the machine's tangential limits, and the
    feed the fastest start from either corner (a = 0 there) with those limits has there (a
    span's A_t, J_t are at most those limits, and none of these grows when they shrink), and with
    |a_t| ≤ A_t, the span may use

        A_t = min over its intervals and axes of (η·A_k − |C_ss,k|·v²) / |T_k|
        J_t = min over its intervals and axes of (η·J_k − |C_sss,k|·v³ − 3|C_ss,k|·v·A_t) / |T_k|

    (each interval takes the larger |T_k|, |C_ss,k|, |C_sss,k| and v of its two ends; η =
    ``EXACT_SHARE`` leaves the axis check its margin), capped by the machine's tangential limits
    and at least the derated shares of :func:`tangential_limits` (where the geometry leaves less,
    the axis check lowers the bound as before). A straight move along one axis gets η·A, η·J of
    that axis instead of the shares of the smallest axis limit.

    J_t falls as A_t grows (the mixed term), so A_t is then chosen in [``ROOM_LOW``·A_t, A_t]
    for the fastest transition from the span's lower corner to its peak
    (:func:`span_room_reference`): any A_t below the room is as safe, with its own J_t.
    """
    sh = shares or Shares()
    floor_a, floor_j = tangential_limits(machine, sh)
    al = EXACT_SHARE * np.asarray(machine.axis_array("max_accel"), dtype=float)
    jl = EXACT_SHARE * np.asarray(machine.axis_array("max_jerk"), dtype=float)
    bounded = axis_jerk_bounded(machine)

    def both(x: np.ndarray) -> np.ndarray:
        x = np.abs(x)
        return np.maximum(x[:-1], x[1:]) if len(x) > 1 else x[:0]

    t1, c2, c3 = both(grid.t1), both(grid.t2), both(grid.t3)
    v_grid = np.asarray(v, dtype=float)
    vv = both(v_grid)
    s_grid = np.asarray(grid.s, dtype=float)
    vv_end = np.append(vv, 0.0)  # reduceat over [lo, hi) needs an index past the last interval
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_t = np.where(t1 > 1e-12, 1.0 / t1, np.inf)
    # the room of the last span asked for from each start point: (end, A_t, J_t); stage two asks
    # again for the same spans as corners are added (a span's room depends on the span only)
    seen_end = np.full(len(vv) + 1, -1)
    seen_am = np.zeros(len(vv) + 1)
    seen_jm = np.zeros(len(vv) + 1)
    # the fastest start of each interval from the corner before it (row 0) and after it (row 1)
    # as last computed: the corner, its feed and the speed (a split span keeps one side's)
    fast = FastStarts.empty(len(vv))

    def limits(ci: np.ndarray, gv: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        starts = ci[:-1]
        if len(starts) == 0:
            return np.zeros(0), np.zeros(0)
        am, jm = seen_am[starts].copy(), seen_jm[starts].copy()
        new = np.flatnonzero(seen_end[starts] != ci[1:])
        if len(new) == 0:
            return am, jm
        lo, hi = ci[new], ci[new + 1]
        # the feed of each interval: at most the bound, the span's peak with the machine's
        # tangential limits, and the fastest start from either corner (near a corner, where the
        # bound rises steeply, the feed is still low)
        g = v_grid if gv is None else np.asarray(gv, dtype=float)
        a_mx, j_mx = machine.max_accel, machine.max_jerk
        top = np.maximum.reduceat(vv_end, np.stack((lo, hi)).T.ravel())[::2]
        peak = reachable_peaks(g[lo], g[hi], s_grid[hi] - s_grid[lo], top, a_mx, j_mx)
        args = (lo, hi, s_grid, vv, t1, c2, c3, inv_t, al, jl, g, peak)
        caps = (a_mx, j_mx, floor_a, floor_j, machine.max_accel, machine.max_jerk, bounded)
        if jit.HAVE_NUMBA:
            am_new, jm_new = _ROOM(*(np.ascontiguousarray(x) for x in args), *caps, *fast)
        else:
            am_new, jm_new = span_room_reference(*args, *caps)
        am[new], jm[new] = am_new, jm_new
        seen_end[lo], seen_am[lo], seen_jm[lo] = hi, am_new, jm_new
        return am, jm

    # what the compiled JMEI loop needs to compute the same limits itself, without calling back
    # into Python (jmei._room_limits; the cache arrays are shared with this closure)
    c = np.ascontiguousarray
    caps_f = np.array([machine.max_accel, machine.max_jerk, floor_a, floor_j], dtype=float)
    limits.room = (  # type: ignore[attr-defined]
        seen_end, seen_am, seen_jm, c(vv_end), c(s_grid), c(vv),
        c(t1), c(c2), c(c3), c(inv_t), c(al), c(jl), caps_f, bool(bounded), *fast,
    )  # fmt: skip
    return limits


def fastest_speed(v0: np.ndarray, dist: np.ndarray, am: float, jm: float) -> np.ndarray:
    """The highest feed a jerk-limited motion starting at feed ``v0`` with zero acceleration has
    after ``dist`` (jerk ``jm`` until the acceleration is ``am``, then ``am``): an upper bound of
    any bell's feed at that distance from its corner with limits at most (``am``, ``jm``)."""
    v0 = np.asarray(v0, dtype=float)
    dist = np.maximum(np.asarray(dist, dtype=float), 0.0)
    t1 = am / jm
    s1 = v0 * t1 + jm * (t1 * t1 * t1) / 6.0
    # jerk phase: jm t³/6 + v0 t − dist = 0 (one real root, Cardano, then Newton)
    p, q = 6.0 * v0 / jm, -6.0 * dist / jm
    r = np.sqrt(q * q / 4.0 + (p * p * p) / 27.0)
    t = np.maximum(np.cbrt(-q / 2.0 + r) + np.cbrt(-q / 2.0 - r), 0.0)
    for _ in range(2):
        t -= (jm * (t * t * t) / 6.0 + v0 * t - dist) / (0.5 * jm * t * t + v0 + 1e-300)
    v_jerk = v0 + 0.5 * jm * t * t
    va = v0 + 0.5 * am * t1
    v_acc = np.sqrt(va * va + 2.0 * am * np.maximum(dist - s1, 0.0))
    return np.where(dist <= s1, v_jerk, v_acc)


def span_room_reference(
    lo: np.ndarray,
    hi: np.ndarray,
    s: np.ndarray,
    vv: np.ndarray,
    t1: np.ndarray,
    c2: np.ndarray,
    c3: np.ndarray,
    inv_t: np.ndarray,
    al: np.ndarray,
    jl: np.ndarray,
    g: np.ndarray,
    peak: np.ndarray,
    a_mx: float,
    j_mx: float,
    floor_a: float,
    floor_j: float,
    max_accel: float,
    max_jerk: float,
    bounded: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """(A_t, J_t) of the spans [lo[i], hi[i]] of :func:`axis_room` (numpy; the reference of
    its compiled kernel, the same float operations)."""
    idx = _ranges(lo, hi)  # the intervals of the spans
    n_i = hi - lo
    offsets = np.concatenate(([0], np.cumsum(n_i)[:-1]))
    fwd = fastest_speed(np.repeat(g[lo], n_i), s[idx + 1] - np.repeat(s[lo], n_i), a_mx, j_mx)
    bwd = fastest_speed(np.repeat(g[hi], n_i), np.repeat(s[hi], n_i) - s[idx], a_mx, j_mx)
    v_i = np.minimum.reduce((vv[idx], np.repeat(peak, n_i), fwd, bwd)) * (1.0 + 1e-9)
    v_i = v_i[:, None]
    t1_, inv_, c2_ = t1[idx], inv_t[idx], c2[idx]
    moves = t1_ > 1e-12
    with np.errstate(invalid="ignore"):
        room_a = np.min(np.where(moves, (al - c2_ * v_i * v_i) * inv_, np.inf), axis=1)
    am = np.clip(np.minimum.reduceat(room_a, offsets), floor_a, max_accel)
    if not bounded:
        return am, np.full(len(lo), floor_j)
    c3_ = c3[idx]

    def room_j(a_t: np.ndarray) -> np.ndarray:
        a_i = np.repeat(a_t, n_i)[:, None]
        with np.errstate(invalid="ignore"):
            rj = (jl - c3_ * (v_i * v_i * v_i) - 3.0 * c2_ * v_i * a_i) * inv_
            rj = np.min(np.where(moves, rj, np.inf), axis=1)
        return np.clip(np.minimum.reduceat(rj, offsets), floor_j, max_jerk)

    # the acceleration room costs jerk room (the mixed term 3·C_ss·v·a_t): A_t is the one in
    # [ROOM_LOW·A_t, A_t] whose J_t(A_t) makes the transition from the lower corner to the span's
    # peak under the machine's limits (dv) fastest, by golden section: the transition time is
    # unimodal in A_t (convex while the transition reaches A_t, rising after). Evaluation 0, all
    # of the acceleration room, is kept unless another is faster. So no jerk room is kept for an
    # acceleration the bell does not use. (The range scales with the room: a larger acceleration
    # limit can still slow a span whose best A_t lies below half of the new room.)
    def t_of(a_t: np.ndarray, j_t: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            three = dv > a_t * a_t / j_t
            return np.where(three, a_t / j_t + dv / a_t, 2.0 * np.sqrt(dv / j_t))

    dv = peak - np.minimum(g[lo], g[hi])
    jm = room_j(am)
    best = t_of(am, jm)
    x_lo, x_hi = ROOM_LOW * am, am.copy()
    active = (dv > 0.0) & (x_lo < x_hi)
    x_c = x_hi - GOLDEN * (x_hi - x_lo)
    x_d = x_lo + GOLDEN * (x_hi - x_lo)
    t_c = t_d = best
    for trial in range(1, ROOM_TRIALS):
        if not np.any(active):
            break
        if trial == 1:
            aa = x_c
        elif trial == 2:
            aa = x_d
        else:
            left = t_c < t_d
            x_hi = np.where(left, x_d, x_hi)
            x_lo = np.where(left, x_lo, x_c)
            x_c, x_d = (
                np.where(left, x_hi - GOLDEN * (x_hi - x_lo), x_d),
                np.where(left, x_c, x_lo + GOLDEN * (x_hi - x_lo)),
            )
            t_c, t_d = np.where(left, t_c, t_d), np.where(left, t_c, t_d)
            aa = np.where(left, x_c, x_d)
        aa = np.where(active, aa, am)
        jt = room_j(aa)
        tt = t_of(aa, jt)
        if trial == 1:
            t_c = tt
        elif trial == 2:
            t_d = tt
        else:
            t_c, t_d = np.where(left, tt, t_c), np.where(left, t_d, tt)
        up = active & (tt < best)
        best = np.where(up, tt, best)
        am, jm = np.where(up, aa, am), np.where(up, jt, jm)
    return am, jm


class FastStarts(NamedTuple):
    """:func:`_room_kernel`'s cache: per interval and side (row 0 from the span's start, row 1
    from its end) the corner of the last fastest start computed there, the corner's feed then
    and the speed (the same corner and feed give the same speed; corner -1: none yet)."""

    corner: np.ndarray  # (2, intervals) int
    feed: np.ndarray  # (2, intervals)
    speed: np.ndarray  # (2, intervals)

    @classmethod
    def empty(cls, n: int) -> FastStarts:
        return cls(np.full((2, n), -1, dtype=np.int64), np.zeros((2, n)), np.zeros((2, n)))


def _ROOM(*args: Any) -> tuple[np.ndarray, np.ndarray]:  # noqa: N802
    """``jmei._room_kernel`` compiled: the same dispatcher as the one the compiled crossing loop
    calls (not a second compilation of it)."""
    return _fused("_room_kernel")(*args)


def _ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The integers of [lo[i], hi[i]) for every i, concatenated (every hi[i] > lo[i])."""
    n = hi - lo
    return np.repeat(lo - (np.cumsum(n) - n), n) + np.arange(int(np.sum(n)))


def stopping_distance(v: float, machine: MachineConfig, shares: Shares | None = None) -> float:
    """Jerk-limited distance from feed v to rest plus the acceleration-limited one (guard)."""
    am, jm = tangential_limits(machine, shares)
    a_ax = float(np.min(machine.axis_array("max_accel")))
    return float(transition_distance(v, 0.0, am, jm)) + v * v / (2.0 * a_ax)


def axis_excess(
    prof: FeedProfile, grid: PathGrid, machine: MachineConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: (s, worst ratio of axis |accel| or |jerk| to its limit) for the profile.

    The geometry is interpolated linearly between grid points (``np.interp``). Compiled with
    numba when it is installed (the same float operations as the numpy reference,
    :func:`axis_excess_reference`, so the same result)."""
    if not jit.HAVE_NUMBA:
        return axis_excess_reference(prof, grid, machine)
    s, v, a, j = probe_profile(prof, grid.s, per_interval=4)
    geo = np.ascontiguousarray(np.hstack((grid.t1, grid.t2, grid.t3)), dtype=float)
    al = np.asarray(machine.axis_array("max_accel"), dtype=float)
    jl = np.asarray(machine.axis_array("max_jerk"), dtype=float)
    bounded = axis_jerk_bounded(machine)
    return s, _EXCESS(s, v, a, j, np.ascontiguousarray(grid.s), geo, al, jl, bounded)


def _excess_kernel(s, v, a, j, xp, geo, al, jl, bounded):  # numba kernel of axis_excess
    n = s.shape[0]
    m = xp.shape[0]
    out = np.empty(n)
    g = np.empty(9)
    cnt = 0  # np.searchsorted(xp, x, side="right") of the last sample (a walk: they run along)
    # np.interp's slope of each geometry column on each interval, computed once per interval
    # (recomputed where the interval changes: the samples run along the profile)
    slopes = np.empty(9)
    k_at = -1
    for i in range(n):
        x = s[i]
        while cnt < m and xp[cnt] <= x:
            cnt += 1
        while cnt > 0 and xp[cnt - 1] > x:
            cnt -= 1
        ki = cnt - 1
        if 0 <= ki < m - 1 and ki != k_at:
            for c in range(9):
                slopes[c] = (geo[ki + 1, c] - geo[ki, c]) / (xp[ki + 1] - xp[ki])
            k_at = ki
        for c in range(9):  # np.interp of each geometry column at x
            if ki < 0:
                g[c] = geo[0, c]
            elif ki >= m - 1:
                g[c] = geo[m - 1, c]
            elif xp[ki] == x:
                g[c] = geo[ki, c]
            else:
                slope = slopes[c]
                r = slope * (x - xp[ki]) + geo[ki, c]
                if np.isnan(r):
                    r = slope * (x - xp[ki + 1]) + geo[ki + 1, c]
                    if np.isnan(r) and geo[ki, c] == geo[ki + 1, c]:
                        r = geo[ki, c]
                g[c] = r
        vi, ai, ji = v[i], a[i], j[i]
        v2 = vi * vi
        v3 = vi**3.0
        va = vi * ai
        worst = 0.0
        for c in range(3):
            acc = g[3 + c] * v2 + g[c] * ai
            q = abs(acc) / al[c]
            if c == 0 or q > worst:
                worst = q
        if bounded:
            wj = 0.0
            for c in range(3):
                jerk = g[6 + c] * v3 + 3.0 * g[3 + c] * va + g[c] * ji
                q = abs(jerk) / jl[c]
                if c == 0 or q > wj:
                    wj = q
            if wj > worst:
                worst = wj
        out[i] = worst
    return out


def axis_excess_reference(
    prof: FeedProfile, grid: PathGrid, machine: MachineConfig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`axis_excess` in numpy (the reference of the compiled kernel)."""
    s, v, a, j = probe_profile(prof, grid.s, per_interval=4)
    t1 = np.column_stack([np.interp(s, grid.s, grid.t1[:, k]) for k in range(3)])
    t2 = np.column_stack([np.interp(s, grid.s, grid.t2[:, k]) for k in range(3)])
    t3 = np.column_stack([np.interp(s, grid.s, grid.t3[:, k]) for k in range(3)])
    vv = v[:, None]
    acc = t2 * vv**2 + t1 * a[:, None]
    jerk = t3 * vv**3 + 3.0 * t2 * (vv * a[:, None]) + t1 * j[:, None]
    al = np.asarray(machine.axis_array("max_accel"))
    jl = np.asarray(machine.axis_array("max_jerk"))
    ratio = np.max(np.abs(acc) / al, axis=1)
    if axis_jerk_bounded(machine):
        ratio = np.maximum(ratio, np.max(np.abs(jerk) / jl, axis=1))
    return s, ratio


def axis_velocity_cap(grid: PathGrid, machine: MachineConfig) -> np.ndarray:
    """[mm/s] (L,) the feed at which the fastest axis reaches its ``max_velocity``: v·|T_k| ≤ V_k,
    with |T_k| the largest of the point and its neighbours (the bound holds between points)."""
    vl = np.asarray(machine.axis_array("max_velocity"), dtype=float)
    t = np.abs(grid.t1)
    if len(t) > 1:
        t = np.maximum(t, np.maximum(np.vstack((t[1:], t[-1:])), np.vstack((t[:1], t[:-1]))))
    with np.errstate(divide="ignore"):
        cap = np.min(vl / np.maximum(t, 1e-300), axis=1)
    return cap * (1.0 - AXIS_VELOCITY_MARGIN)


def _with_axis_velocity(grid: PathGrid, machine: MachineConfig) -> PathGrid:
    return replace(grid, vmax=np.minimum(grid.vmax, axis_velocity_cap(grid, machine)))


def _needs_split(grid: PathGrid, v: np.ndarray, v_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(sub-interval count, grading) per interval whose stage-one feed changes too much for the
    piecewise-linear α between points; ramps from rest are graded (equal feed steps).

    The step is a share of the top feed ``v_scale`` and, on an interval of a slower move, of
    that move's programmed feed: a ramp from a corner into a slow arc is followed as finely as
    one into a fast line (one interval from a near-stop to 1 mm/s left stage two a staircase
    that crawled at the corner's 0.001 mm/s for the whole interval)."""
    dv = np.abs(np.diff(v))
    feed = np.maximum(grid.v_feed[:-1], grid.v_feed[1:])
    scale = np.minimum(max(v_scale, 1e-9), np.maximum(feed, 1e-9))
    n = np.ceil(dv / (RAMP_STEP * scale)).astype(int)
    lo = np.minimum(v[:-1], v[1:])
    rest = lo < 0.25 * dv
    grading = np.where(rest, np.where(v[:-1] <= v[1:], 1, -1), 0)
    n = np.minimum(n, np.maximum(1, (np.diff(grid.s) / MIN_SPACING).astype(int)))
    return np.clip(n, 1, 64), grading


def plan_window(
    path: Path,
    grid: PathGrid,
    machine: MachineConfig,
    stage_one: StageOneFn,
    *,
    v_start: float,
    alpha_start: float,
    merge: str = "paper",
    shares: Shares | None = None,
    corner_at: float | None = None,
) -> tuple[JmeiResult, StageOne, WindowStats, PathGrid]:
    """Stage one (with a-posteriori grid refinement), stage two and the axis check.

    ``corner_at``: an arc length that must be a corner of the plan (the grid point there; the
    re-plan of a committed part keeps its end a corner, whatever the refinement does)."""
    sh = shares or Shares()
    am, jm = tangential_limits(machine, sh)
    stats = WindowStats(windows=1)
    grid = _with_axis_velocity(grid, machine)
    so = stage_one(grid, machine, alpha_start, grid.vmax)
    stats.stage_one_solve_s += so.solve_time_s
    v_scale = float(np.max(grid.v_feed))
    for _ in range(REFINE_ROUNDS):
        split, grading = _needs_split(grid, so.v, v_scale)
        if not np.any(split > 1):
            break
        grid = refine_grid(
            path, machine, grid, split, grading, geo_jerk=geo_jerk_share(machine, sh)
        )
        grid = _with_axis_velocity(grid, machine)
        so = stage_one(grid, machine, alpha_start, grid.vmax)
        stats.stage_one_solve_s += so.solve_time_s
    stats.grid_points = grid.size
    first = so
    vmax = grid.vmax.copy()
    res: JmeiResult | None = None
    worst = 0.0
    s_worst = float(grid.s[0])
    for rnd in range(CHECK_ROUNDS):
        if rnd > 0:
            lowered = _stage_one_lowered(stage_one, grid, machine, alpha_start, v_start, vmax)
            if lowered is None:
                # the lowered caps leave the committed feed no room to slow down: keep the last
                # round's plan and say so (the run-time verifier measures the setpoints)
                why = "(the lowered bound leaves the start no room)"
                _unconverged(stats, worst, s_worst, why, "")
                break
            so = lowered
            stats.stage_one_solve_s += so.solve_time_s
        limits = axis_room(grid, so.v, machine, sh) if sh.exact else None
        res = jmei(
            grid.s,
            so.v,
            am,
            jm,
            v_start=v_start,
            merge=merge,
            extra_corners=_corner_index(grid, corner_at),
            span_limits=limits,
            pass_dips=sh.pass_dips,
        )
        s_bad, ratio = axis_excess(res.profile, grid, machine)
        stats.check_rounds = rnd + 1
        over = ratio > CHECK_TARGET
        worst = float(np.max(ratio, initial=0.0))
        if not np.any(over):
            if sh.relax and merge == "scan":
                res = _polished(res, grid, so.v, machine, am, jm, v_start, corner_at, limits)
            break
        s_worst = float(s_bad[int(np.argmax(ratio))])
        if rnd == CHECK_ROUNDS - 1:
            at_start = s_worst - grid.s[0] < 1e-3 + 1e-9
            note = " (the window's committed start)" if at_start else ""
            _unconverged(stats, worst, s_worst, f"in {CHECK_ROUNDS} rounds", note)
            break
        # lower the bound around each offending sample (grid points within a period's travel)
        prof_s, prof_v = res.profile.s, res.profile.v
        bad_s = s_bad[over]
        bad_r = ratio[over]
        lo = np.searchsorted(grid.s, bad_s, side="right") - 1
        factor = np.full(grid.size, 1.0)
        for off in (-1, 0, 1, 2):
            k = np.clip(lo + off, 0, grid.size - 1)
            np.minimum.at(factor, k, np.maximum(0.5, 0.99 * np.sqrt(CHECK_TARGET / bad_r)))
        v_here = np.interp(grid.s, prof_s, prof_v)
        new_cap = np.where(factor < 1.0, v_here * factor, np.inf)
        vmax = np.minimum(vmax, new_cap)
        vmax[0] = max(vmax[0], v_start)
    assert res is not None and first is not None
    stats.corners = res.corners
    stats.corners_merged = res.corners_merged
    stats.corners_added = res.corners_added
    stats.mttp_time_s = first.time_s
    return res, first, stats, grid


def _polished(
    res: JmeiResult,
    grid: PathGrid,
    v: np.ndarray,
    machine: MachineConfig,
    am: float,
    jm: float,
    v_start: float,
    corner_at: float | None,
    limits: SpanLimits | None,
) -> JmeiResult:
    """The checked plan with its staircases tried as gentle bells
    (:func:`~cnc_emu.planning.jmei.relax_staircases`), kept only if the axis check passes on the
    result. Done once, after the check's rounds: inside them a gentle bell can cost more rounds
    of lowering than it gains (and each try costs bells and crossing tests).

    ``v`` is the bound stage two planned under (the last round's); the corners kept are those
    found in it, the ends and the window's committed corner."""
    gb = np.maximum(np.asarray(v, dtype=float), 0.0).copy()
    gb[0] = min(gb[0], v_start)
    ci = np.searchsorted(grid.s, res.corner_s)
    keep = ci[np.isin(res.corner_s, res.found_s)]
    extra = _corner_index(grid, corner_at)
    anchors = np.union1d(keep, [0, grid.size - 1] + ([] if extra is None else extra.tolist()))
    new = relax_staircases(res, grid.s, gb, anchors, am, jm, limits)
    if new is res:
        return res
    _, ratio = axis_excess(new.profile, grid, machine)
    return res if np.any(ratio > CHECK_TARGET) else new


def _corner_index(grid: PathGrid, s: float | None) -> np.ndarray | None:
    """The grid point at arc length ``s`` (within 1e-9 mm) as an extra corner, or None."""
    if s is None:
        return None
    k = int(np.searchsorted(grid.s, s - 1e-9))
    if 0 < k < grid.size and abs(float(grid.s[k]) - s) <= 1e-9:
        return np.array([k])
    return None


def _stage_one_lowered(
    stage_one: StageOneFn,
    grid: PathGrid,
    machine: MachineConfig,
    alpha_start: float,
    v_start: float,
    vmax: np.ndarray,
) -> StageOne | None:
    """Stage one on the caps the axis check lowered. The window starts from the previous
    window's stage-one value; when the lowered caps leave that value no room to slow down, it
    starts from the committed feed itself (which the bells start from anyway). None when even
    that is not controllable."""
    try:
        return stage_one(grid, machine, alpha_start, vmax)
    except InfeasibleError:
        if alpha_start <= v_start * v_start:
            return None
    try:
        return stage_one(grid, machine, v_start * v_start, vmax)
    except InfeasibleError:
        return None


def _unconverged(stats: WindowStats, worst: float, at: float, why: str, note: str) -> None:
    stats.extra["axis_check_unconverged"] = 1
    stats.extra["axis_check_ratio"] = worst
    stats.extra["axis_check_at_s"] = at
    warnings.warn(
        f"axis check did not converge {why}: the profile reaches {worst:.3f}× an axis limit "
        f"(target {CHECK_TARGET}) at s={at:.6g} mm{note}",
        PlanningWarning,
        stacklevel=3,
    )


def stop_runs(path: Path) -> Iterator[tuple[int, _RunEnd]]:
    """Stop-to-stop runs (first segment, last segment), found lazily: the last one as the
    windows reach it (a lazy path is not built up to the next stop before planning)."""
    a = 0
    while True:
        b = _RunEnd(path, a)
        yield a, b
        a = int(b) + 1
        if not path.has_segment(a):
            return


class _RunEnd:
    """The last segment of the run from segment ``a``: the first ``e ≥ a`` with a stop
    junction after it, or the path's last segment. ``e < b`` and ``e >= b`` look only as far
    as ``e``; ``int(b)`` finds it."""

    def __init__(self, path: Path, a: int) -> None:
        self.path = path
        self.a = a
        self._seen = a  # no run end in [a, _seen)
        self._end: int | None = None

    def _ends_by(self, e: int) -> bool:
        """True when the run ends at or before segment ``e``."""
        while self._end is None and self._seen <= e:
            k = self._seen
            if not self.path.has_segment(k + 1) or self.path.junctions[k].stop:
                self._end = k
            self._seen += 1
        return self._end is not None and self._end <= e

    def __gt__(self, e: int) -> bool:  # b > e, e < b
        return not self._ends_by(e)

    def __le__(self, e: int) -> bool:  # b <= e, e >= b
        return self._ends_by(e)

    def __lt__(self, e: int) -> bool:  # b < e, e > b
        return self._ends_by(e - 1)

    def __ge__(self, e: int) -> bool:  # b >= e, e <= b
        return not self._ends_by(e - 1)

    def __int__(self) -> int:
        while self._end is None:
            self._ends_by(self._seen)
        return self._end

    __index__ = __int__

    def __add__(self, k: int) -> int:
        return int(self) + k

    __radd__ = __add__

    def __sub__(self, k: int) -> int:
        return int(self) - k


def dwell(s: float, seconds: float) -> FeedProfile:
    """A wait of ``seconds`` at rest at arc length ``s`` (one piece of zero jerk)."""
    return FeedProfile(
        t=np.array([0.0, seconds]),
        s=np.array([s, s]),
        v=np.zeros(2),
        a=np.zeros(1),
        j=np.zeros(1),
    )


def plan_chunks(
    path: Path,
    machine: MachineConfig,
    stage_one: StageOneFn,
    *,
    merge: str = "paper",
    window_factor: float = 4.0,
    min_points: int = 252,
    stats_out: WindowStats | None = None,
    shares: Shares | None = None,
) -> Iterator[FeedProfile]:
    """Yield committed chunks (local time from 0, global s) of the plan of ``path``."""
    # an upper bound of every feed in a multi-segment run (programmed feeds are capped at
    # max_feed; a rapid is a run of its own, bounded by stops): the window does not depend on
    # the program
    v_top = machine.max_feed
    sh = shares or Shares()
    d_stop = stopping_distance(v_top, machine, sh)
    win_len = window_factor * d_stop
    guard = 2.0 * d_stop
    total = stats_out if stats_out is not None else WindowStats()
    geo = geo_jerk_share(machine, sh)
    if path.start_dwell_s > 0:
        yield dwell(0.0, path.start_dwell_s)
    for a, b in stop_runs(path):
        seg = a
        s_commit = float(path.s_start[a])
        v_c, alpha_c = 0.0, 0.0
        base: PathGrid | None = None  # unrefined grid of the run's segments from the commit on
        head: PathGrid | None = None  # the committed corner's point of the last (refined) grid
        # the committed part of the last window, held until the next window confirms that it
        # can start where this part ends (_Held); re-planned with a lower end otherwise
        held: _Held | None = None
        while True:
            # the window: whole segments from `seg` until long enough past the commit point
            e = seg
            while e < b and path.s_start[e + 1] - s_commit < win_len:
                e += 1
            if base is not None and e < base.last_segment:
                # shorter than what is built (after a longer look-ahead): this window's own grid
                grid = build_grid(path, machine, seg, e, min_points=min_points, geo_jerk=geo)
            else:
                base = _extend(path, machine, base, seg, e, s_commit, min_points, geo)
                grid = base
            if head is not None:
                grid = _after(head, grid, s_commit)
            window = _plan_counted(path, grid, machine, stage_one, v_c, alpha_c, merge, sh, total)
            res, so, grid, note = window
            tries = 0
            while held is not None and (v_cap := _start_limited(res, note, v_c)) is not None:
                # this window cannot start at the committed feed (its look-ahead found what the
                # last one could not see): the last window again, with its end capped at the
                # feed this one can start from, so that the feed never steps (again, a little
                # lower each time, where the lower start lets this window start lower still)
                cap = v_cap * (1.0 - REPLAN_MARGIN * (2**tries - 1))
                again = held.replan(cap, path, machine, stage_one, merge, sh)
                tries += 1
                if again is None or tries > REPLAN_TRIES:
                    break
                held, v_c = again, again.v_end
                window = _plan_counted(
                    path, grid, machine, stage_one, v_c, alpha_c, merge, sh, total
                )
                res, so, grid, note = window
            if held is not None:
                yield held.emit(total)
                held = None
            window_end = float(path.s_start[e + 1])
            if e >= b:
                _count(total, res, so, grid, s_commit, np.inf)
                yield _with_bound(res.profile, grid, so, s_commit, np.inf, note)
                break
            # commit up to the last corner at least `guard` before the window end
            ok = np.flatnonzero((res.corner_s <= window_end - guard) & (res.corner_s > s_commit))
            if len(ok) == 0:
                if e < b:
                    win_len *= 2.0  # no corner to commit at yet: look further ahead
                    continue
            k = int(ok[-1])
            s_next = float(res.corner_s[k])
            held = _Held(grid, v_c, alpha_c, s_commit, s_next, res, so, note)
            v_c = held.v_end
            s_commit = s_next
            gi = int(np.searchsorted(grid.s, s_commit - 1e-9))
            alpha_c = float(so.v[gi] ** 2)
            seg = int(grid.seg[gi])
            head = _take(grid, np.array([gi]))
            win_len = window_factor * d_stop
        b = int(b)
        wait = path.junctions[b].dwell_s if path.has_segment(b + 1) else path.end_dwell_s
        if wait > 0:
            yield dwell(float(path.s_start[b + 1]), wait)


START_TOLERANCE = 1e-9  # [mm/s] a window may start this far below the committed feed
REPLAN_TRIES = 6  # re-plans of the last window with a lower end before giving up
REPLAN_MARGIN = 0.01  # the k-th re-plan caps the end (2^k - 1) % below the next window's start


def _plan_counted(
    path: Path,
    grid: PathGrid,
    machine: MachineConfig,
    stage_one: StageOneFn,
    v_start: float,
    alpha_start: float,
    merge: str,
    sh: Shares,
    total: WindowStats,
    corner_at: float | None = None,
) -> tuple[JmeiResult, StageOne, PathGrid, dict]:
    """One window by :func:`plan_window`, its figures added to ``total``."""
    t0 = time.perf_counter()
    res, so, st, grid = plan_window(
        path,
        grid,
        machine,
        stage_one,
        v_start=v_start,
        alpha_start=alpha_start,
        merge=merge,
        shares=sh,
        corner_at=corner_at,
    )
    total.extra["stage_two_s"] = total.extra.get("stage_two_s", 0.0) + (
        time.perf_counter() - t0 - st.stage_one_solve_s
    )
    total.stage_one_solve_s += st.stage_one_solve_s
    total.corners_added += st.corners_added  # per window (the overlap counts twice)
    total.check_rounds = max(total.check_rounds, st.check_rounds)
    unconverged = "axis_check_unconverged" in st.extra
    if unconverged:
        total.extra["axis_check_unconverged"] = total.extra.get("axis_check_unconverged", 0) + 1
        total.extra["axis_check_ratio"] = max(
            total.extra.get("axis_check_ratio", 0.0), st.extra["axis_check_ratio"]
        )
    total.windows += 1
    total.grid_points += st.grid_points
    keys = ("axis_check_ratio", "axis_check_at_s") if unconverged else ()
    note = {k: st.extra[k] for k in keys}
    return res, so, grid, note


def _start_limited(res: JmeiResult, note: dict, v_c: float) -> float | None:
    """The feed to cap the last window's end at when this window cannot start at ``v_c``: it
    starts lower, or its axis check did not converge before its first corner after the start
    (the bell out of the committed feed is what breaks the limit). None when it can."""
    v0 = float(res.profile.v[0])
    if v0 < v_c - START_TOLERANCE:
        return v0
    at = note.get("axis_check_at_s")
    if at is not None and len(res.corner_s) > 1 and at < float(res.corner_s[1]):
        return v_c * 0.99 * math.sqrt(CHECK_TARGET / max(note["axis_check_ratio"], CHECK_TARGET))
    return None


@dataclass(slots=True)
class _Held:
    """The committed part [s0, s1] of a window's plan, not yet handed on."""

    grid: PathGrid
    v_start: float
    alpha_start: float
    s0: float
    s1: float
    res: JmeiResult
    so: StageOne
    note: dict

    @property
    def _corner(self) -> int:
        return int(np.argmin(np.abs(self.res.corner_s - self.s1)))

    @property
    def v_end(self) -> float:
        return float(self.res.corner_v[self._corner])

    def emit(self, total: WindowStats) -> FeedProfile:
        _count(total, self.res, self.so, self.grid, self.s0, self.s1)
        n_pieces = int(self.res.corner_piece[self._corner])
        return _with_bound(
            self.res.profile.slice(0, n_pieces), self.grid, self.so, self.s0, self.s1, self.note
        )

    def replan(
        self,
        v_cap: float,
        path: Path,
        machine: MachineConfig,
        stage_one: StageOneFn,
        merge: str,
        sh: Shares,
    ) -> _Held | None:
        """The same window with the feed at s1 capped at ``v_cap``; None when that plan would
        not start at this one's committed feed, or has no corner at s1."""
        gi = int(np.searchsorted(self.grid.s, self.s1 - 1e-9))
        vmax = self.grid.vmax.copy()
        vmax[gi] = min(vmax[gi], max(v_cap, 0.0))
        scratch = WindowStats()
        res, so, grid, note = _plan_counted(
            path,
            replace(self.grid, vmax=vmax),
            machine,
            stage_one,
            self.v_start,
            self.alpha_start,
            merge,
            sh,
            scratch,
            corner_at=self.s1,
        )
        at = np.flatnonzero(np.abs(res.corner_s - self.s1) <= 1e-9)
        if len(at) == 0 or res.profile.v[0] < self.v_start - START_TOLERANCE:
            return None
        again = _Held(grid, self.v_start, self.alpha_start, self.s0, self.s1, res, so, note)
        return again if again.v_end <= v_cap + START_TOLERANCE else None


def _take(g: PathGrid, sel: np.ndarray) -> PathGrid:
    """The grid points ``sel`` (an index array or a mask) of ``g``."""
    seg = g.seg[sel]
    return PathGrid(
        s=g.s[sel],
        seg=seg,
        u=g.u[sel],
        t1=g.t1[sel],
        t2=g.t2[sel],
        t3=g.t3[sel],
        vmax=g.vmax[sel],
        v_feed=g.v_feed[sel],
        first_segment=int(seg[0]) if len(seg) else g.first_segment,
        last_segment=g.last_segment,
    )


def _cat(a: PathGrid, b: PathGrid) -> PathGrid:
    def c(name: str) -> np.ndarray:
        return np.concatenate((getattr(a, name), getattr(b, name)))

    return PathGrid(
        s=c("s"),
        seg=c("seg"),
        u=c("u"),
        t1=c("t1"),
        t2=c("t2"),
        t3=c("t3"),
        vmax=c("vmax"),
        v_feed=c("v_feed"),
        first_segment=a.first_segment if a.size else b.first_segment,
        last_segment=b.last_segment,
    )


def _extend(
    path: Path,
    machine: MachineConfig,
    base: PathGrid | None,
    seg: int,
    e: int,
    s_commit: float,
    min_points: int,
    geo_jerk: float,
) -> PathGrid:
    """The unrefined grid of segments ``seg..e``: what is built already (from the commit point
    on) and the new segments only. The last built segment is built again with the new ones, for
    the bounds and the cap of the junction after it; its points before that junction are kept."""
    if base is None or base.last_segment < seg:
        return build_grid(path, machine, seg, e, min_points=min_points, geo_jerk=geo_jerk)
    keep = base.s >= s_commit - 1e-9
    if e == base.last_segment:
        return _take(base, keep)
    fresh = build_grid(
        path, machine, base.last_segment, e, min_points=min_points, geo_jerk=geo_jerk
    )
    s_split = float(path.s_start[base.last_segment + 1])
    old = _take(base, keep & (base.s < s_split - 1e-9))
    return _cat(old, _take(fresh, fresh.s >= s_split - 1e-9))


def _after(head: PathGrid, grid: PathGrid, s_commit: float) -> PathGrid:
    """The window's grid: the committed corner's point (from the refined grid it was found on),
    then the unrefined points after it (refinement is not carried into the next window)."""
    return _cat(head, _take(grid, grid.s > s_commit + 1e-9))


def _count(total: WindowStats, res: JmeiResult, so: StageOne, grid: PathGrid, s0, s1) -> None:
    """Add the corners and the stage-one time of the committed part [s0, s1)."""

    def inside(x: np.ndarray) -> int:
        return (
            int(np.sum((x >= s0 - 1e-9) & (x < s1 - 1e-9)))
            if s1 < np.inf
            else int(np.sum(x >= s0 - 1e-9))
        )

    total.corners += inside(res.found_s)
    total.corners_merged += inside(res.merged_s)
    sel = (grid.s >= s0 - 1e-9) & (grid.s <= s1 + 1e-9)
    if np.sum(sel) >= 2:
        total.mttp_time_s += traversal_time(grid.s[sel], so.v[sel] ** 2)


def _with_bound(
    prof: FeedProfile, grid: PathGrid, so: StageOne, s0, s1, stats: dict | None = None
) -> FeedProfile:
    sel = (grid.s >= s0 - 1e-9) & (grid.s <= s1 + 1e-9)
    return replace(prof, bound_s=grid.s[sel], bound_v=so.v[sel], stats=dict(stats or {}))


_EXCESS = jit.lazy_njit(_excess_kernel)
