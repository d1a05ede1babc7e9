"""A floor under the machining time of any jerk-bounded path that stays within G64 P (issue 10).

LinuxCNC blends a corner with no jerk limit; a jerk-bounded path cannot. At a corner that turns by
θ the path's velocity component across the corner (along the in-plane normal n of the bisector)
must go from +w to −w, w = v·sin(θ/2), with that component's jerk at most
J_n = Σ_k J_k·|n_k| (the most the axis jerk limits allow along n). Let
e = n + |b|·tan(θ/2) be the deviation across the corner's "V" (b along the bisector, apex at 0):
e = 0 on both arms, e is 1/cos(θ/2)-Lipschitz, so a path within P of the programmed moves keeps e
within [e_min − P/cos(θ/2), e_max + P/cos(θ/2)], e_min, e_max over the moves in the window. At a
speed held through the manoeuvre, b runs at v·cos(θ/2) and e(t) = n(t) + w·|t| is a function of
time whose jerk is n's: it must turn through the V's kink (slope change −2w) inside a band of
width S = e_max − e_min + 2P/cos(θ/2), over the window the arms give. The narrowest band any
such n needs is a linear programme (piecewise-constant jerk on a time grid, its initial state
free, |n″| ≤ A_n = Σ_k A_k·|n_k|, the band only on the window). In units of S and
t₀ = (S/J_n)^(1/3) it depends only on λ = (arm length along b)·tan(θ/2)/S on each side and on
Ã = A_n·t₀²/S, so the largest feasible w̃ = w·t₀/S is tabulated over a grid of (Ã, λ₁, λ₂), each
entry by bisection when first needed, and read where it is looser (λ rounded down, Ã up, the
window beyond :data:`WINDOW` t₀ dropped: all three only raise the bound). With long arms the
minimum-time bang-bang reversal (checked against ruckig in the tests) deviates from the V by
w·τ/3, τ = √(2w/J_n), so it allows w = (3S/√2)^(2/3)·J_n^(1/3); the LP finds a narrower
profile, a weave across the band (n′ swings between 0.46 and 1.33 w before the corner) that meets
the kink at the right phase: 0.768 of the band at that w, w̃ 1.97 against 1.65. A legal path,
not a useful one: the bound is the LP's, not the bang-bang's.

Every corner gets that bound, and so does every pair of moves up to :data:`CLUSTER` moves apart
(a corner rounded by a cluster of short moves: the V of the two outer moves, the moves between
widening the band), each at the path position of its apex. The time floor is then the fastest
profile under those caps, the feed and the machine's tangential acceleration with no jerk limit
at all (each cap propagated at ±A): a lower bound on TFSS's time that a better planner or better
smoothing could approach, not a time any planner is expected to reach.

Assumptions (said, not proven): the speed is held through each corner's manoeuvre (a few ms), the
path passes the program's moves in order, and a corner's neighbours beyond its window do not
matter (dropping them only loosens the bound). The tests check that TFSS, which keeps the limits
and P, never passes a corner faster than its cap.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from cnc_emu.bench.figures import Benchmark, Figure, benchmark
from cnc_emu.config import MachineConfig
from cnc_emu.gcode.program import PathMode
from cnc_emu.geometry import Path, SegmentKind
from cnc_emu.geometry.path import stops_motion

CLUSTER = (0, 1, 2, 3, 5, 8)  # moves between the two arms of a corner's V
MAX_TURN = math.radians(150.0)  # sharper corners are left to the feed and the stop rule
MIN_TURN = math.radians(0.5)
WINDOW = 8.0  # [t₀] the band is imposed over at most this time on each side
LAMBDAS = np.geomspace(0.25, 32.0, 13)  # the table's λ grid (factor 1.5)
ACCELS = np.geomspace(1.0, 64.0, 7)  # the table's Ã = A_n·t₀²/S grid (factor 2)
GRID_MARGIN = 1.01  # the piecewise-constant jerk on the grid restricts the LP: raise w̃ by this


def reversal_dip(w: float, jerk: float, accel: float = math.inf) -> tuple[float, float]:
    """(duration, deviation) of the minimum-time reversal of a velocity component from +w to −w
    at rest in acceleration at both ends, with |jerk| ≤ ``jerk`` and |accel| ≤ ``accel``: the
    deviation is how far it falls short of the V (velocity +w then −w, kink at mid-time)."""
    if w <= 0.0:
        return 0.0, 0.0
    tau = math.sqrt(2.0 * w / jerk)  # triangular acceleration: J τ² = 2w
    if jerk * tau <= accel:
        return 2.0 * tau, w * tau / 3.0
    tj = accel / jerk
    h = (w - accel**2 / (2.0 * jerk)) / accel  # half of the constant-acceleration phase
    dip = jerk * tj**3 / 6.0 + accel**2 / (2.0 * jerk) * h + accel * h * h / 2.0
    return 2.0 * (tj + h), dip


def _grid(t1: float, t2: float, n: int) -> np.ndarray:
    n1 = max(8, int(round(n * t1 / (t1 + t2))))
    n2 = max(8, n - n1)
    return np.concatenate([np.linspace(-t1, 0.0, n1 + 1)[:-1], np.linspace(0.0, t2, n2 + 1)])


def min_band(w: float, t1: float, t2: float, acc: float = math.inf, n: int = 100) -> float:
    """Narrowest band (in units of S, with J = 1) that e(t) = n(t) + w|t| can stay in over
    [−t1, t2] with |n‴| ≤ 1 (piecewise constant on ``n`` intervals) and |n″| ≤ ``acc``, n's
    initial state free."""
    return band_solution(w, t1, t2, acc, n)[0]


def band_solution(
    w: float, t1: float, t2: float, acc: float = math.inf, n: int = 100
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`min_band`'s LP: (width, time grid, initial (n, n′, n″), jerk on each interval)."""
    from scipy.optimize import linprog

    t = _grid(t1, t2, n)
    h = np.diff(t)
    m = len(h)
    # states (n, v, a) at the grid points as linear maps of x = [n0, v0, a0, u_0 .. u_{m-1}]
    pos = np.zeros((m + 1, 3 + m))
    vel = np.zeros((m + 1, 3 + m))
    accel = np.zeros((m + 1, 3 + m))
    pos[0, 0] = vel[0, 1] = accel[0, 2] = 1.0
    for k in range(m):
        hk = h[k]
        pos[k + 1] = pos[k] + vel[k] * hk + accel[k] * hk**2 / 2
        vel[k + 1] = vel[k] + accel[k] * hk
        accel[k + 1] = accel[k]
        pos[k + 1, 3 + k] += hk**3 / 6
        vel[k + 1, 3 + k] += hk**2 / 2
        accel[k + 1, 3 + k] += hk
    # variables z = [x, lo, hi]; lo ≤ pos + w|t| ≤ hi
    nv = 3 + m + 2
    e = np.hstack([pos, np.zeros((m + 1, 2))])
    up = e.copy()
    up[:, -1] = -1.0  # pos − hi ≤ −w|t|
    low = -e
    low[:, -2] = 1.0  # lo − pos ≤ w|t|
    rows, rhs = [up, low], [-w * np.abs(t), w * np.abs(t)]
    if math.isfinite(acc):  # n″ is piecewise linear: its bound at the grid points is exact
        ac = np.hstack([accel, np.zeros((m + 1, 2))])
        rows += [ac, -ac]
        rhs += [np.full(m + 1, acc), np.full(m + 1, acc)]
    a_ub = np.vstack(rows)
    b_ub = np.concatenate(rhs)
    c = np.zeros(nv)
    c[-1], c[-2] = 1.0, -1.0
    bounds = [(None, None)] * 3 + [(-1.0, 1.0)] * m + [(None, None)] * 2
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status != 0:
        raise RuntimeError(f"band LP failed: {res.message}")
    return float(res.fun), t, res.x[:3], res.x[3 : 3 + m]


def max_transverse_speed(lam1: float, lam2: float, acc: float = math.inf, n: int = 100) -> float:
    """Largest w̃ = w·t₀/S for which a jerk-bounded e fits the band S over arms λ₁, λ₂ with
    |n″| ≤ ``acc`` (in units of S/t₀²; module docstring), by bisection on :func:`min_band`
    (feasibility is monotone in the speed: a feasible path run slower stays feasible)."""
    lo, hi = 0.05, 60.0

    def fits(wt: float) -> bool:
        t1, t2 = min(lam1 / wt, WINDOW), min(lam2 / wt, WINDOW)
        return min_band(wt, t1, t2, acc, n) <= 1.0

    if fits(hi):
        return math.inf
    for _ in range(28):
        mid = math.sqrt(lo * hi)
        if fits(mid):
            lo = mid
        else:
            hi = mid
        if hi / lo < 1.004:
            break
    return hi


@functools.cache
def _entry(q: int, i: int, j: int) -> float:
    if i > j:
        return _entry(q, j, i)
    wt = max_transverse_speed(float(LAMBDAS[i]), float(LAMBDAS[j]), float(ACCELS[q]))
    return wt * GRID_MARGIN


def table_speed(acc: float, lam1: float, lam2: float) -> float:
    """w̃ max from the (Ã, λ₁, λ₂) table, read where it is looser (λ rounded down, Ã rounded up;
    raised by :data:`GRID_MARGIN` for the LP's grid); entries are solved when first read."""
    i, j = (int(x) for x in np.searchsorted(LAMBDAS, [lam1, lam2], side="right") - 1)
    q = int(np.searchsorted(ACCELS, acc, side="left"))
    if i < 0 or j < 0 or q >= len(ACCELS):
        return math.inf  # outside the table: no bound (loose, not wrong)
    return _entry(q, i, j)


@dataclass(frozen=True)
class CornerCap:
    s: float  # [mm] where on the programmed path (the apex's nearest point, by arc length)
    v: float  # [mm/s] no jerk-bounded path within P passes there faster
    turn: float  # [rad] θ of the V
    moves: int  # programmed moves between the V's arms (0: a plain corner)


@dataclass(frozen=True)
class TimeFloor:
    time_s: float  # [s] the floor: caps, feed and tangential acceleration, no jerk limit
    caps: list[CornerCap]
    s: np.ndarray  # [mm] the polyline's vertices by arc length
    v: np.ndarray  # [mm/s] the floor profile at them


def _polyline(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, per-move feed, tolerance, stop flag at the move's start, rapid flag."""
    pts, feed, tol, stop, rapid = [], [], [], [], []
    event_s = {round(float(e.s), 9) for e in path.events if stops_motion(e.event)}
    for i, seg in enumerate(path.segments):
        c = seg.curve
        u0, u1 = c.interval
        k = 1 if type(c).__name__ == "Line" else max(2, int(math.ceil(float(c.length) / 0.05)))
        us = np.linspace(u0, u1, k + 1)
        p = np.asarray(c.derivatives(us, 0)[0], dtype=float)
        if not pts:
            pts.append(p[0])
        stopped = i == 0 or _must_stop(path, i - 1, event_s)
        p_tol = seg.blend_tolerance if seg.blend_tolerance is not None else math.nan
        for q in range(k):
            pts.append(p[q + 1])
            feed.append(seg.feed)
            tol.append(p_tol)
            stop.append(stopped and q == 0)
            rapid.append(seg.kind is SegmentKind.RAPID)
    return (np.asarray(pts), np.asarray(feed), np.asarray(tol), np.asarray(stop),
            np.asarray(rapid))  # fmt: skip


def _must_stop(path: Path, k: int, event_s: set[float]) -> bool:
    """Whether the program itself makes motion rest at junction k: a dwell, an exact stop mode
    (G61, G61.1) after a feed move, a reversal, or a pause, tool change or program end there. Not
    the planners' own stops at rapids (LinuxCNC blends those)."""
    j = path.junctions[k]
    if not j.stop:
        return False
    a = path.segments[k]
    return (
        j.dwell_s > 0.0
        or (a.kind is SegmentKind.FEED and a.path_mode is not PathMode.BLEND)
        or j.turn_angle > math.pi * 0.999
        or round(float(path.s_start[k + 1]), 9) in event_s
    )


def corner_caps(path: Path, machine: MachineConfig, outside: bool = True) -> list[CornerCap]:
    """Speed caps of every corner and corner cluster of ``path`` (built with smoothing "off", so
    that its moves are the programmed ones). ``outside=False``: for paths that never pass outside
    the programmed moves (e ≤ e_max, as every corner blend does): the band is P/cos(θ/2)
    narrower, so the caps are lower — not a floor for every path, one for blends."""
    pts, _, tol, _, _ = _polyline(path)
    jl = np.asarray(machine.axis_array("max_jerk"), dtype=float)
    al = np.asarray(machine.axis_array("max_accel"), dtype=float)
    d = np.diff(pts, axis=0)
    ln = np.linalg.norm(d, axis=1)
    good = ln > 1e-9
    u = np.where(good[:, None], d / np.maximum(ln, 1e-300)[:, None], 0.0)
    s_v = np.concatenate([[0.0], np.cumsum(ln)])
    caps: list[CornerCap] = []
    nm = len(d)
    for gap in CLUSTER:
        for i in range(nm - gap - 1):
            j = i + gap + 1
            if not (good[i] and good[j]):
                continue
            p_tol = tol[j] if not math.isnan(tol[j]) else machine.corner_tolerance
            if math.isnan(p_tol) or p_tol <= 0.0:
                continue
            cos_t = float(np.clip(u[i] @ u[j], -1.0, 1.0))
            theta = math.acos(cos_t)
            if not MIN_TURN <= theta <= MAX_TURN:
                continue
            bis = u[i] + u[j]
            bis /= np.linalg.norm(bis)
            nrm = u[i] - u[j]  # in the plane of the two arms, towards the corner's outside
            nrm /= np.linalg.norm(nrm)
            # apex: where the two arms' lines meet in that plane (projected: 1-Lipschitz)
            a0, b0 = pts[i + 1], pts[j]  # end of arm i, start of arm j
            m2 = np.array([[u[i] @ u[i], -(u[i] @ u[j])], [u[i] @ u[j], -(u[j] @ u[j])]])
            rhs = np.array([(b0 - a0) @ u[i], (b0 - a0) @ u[j]])
            ti, tj = np.linalg.solve(m2, rhs)
            if ti < -1e-12 or tj > 1e-12:
                continue  # the arms' lines meet behind arm i's end or ahead of arm j's start
            apex = 0.5 * (a0 + ti * u[i] + b0 + tj * u[j])
            rel = pts[i : j + 2] - apex
            bb, nn = rel @ bis, rel @ nrm
            if np.any(np.diff(bb) <= 0.0):
                continue  # the moves do not advance along the bisector: no V
            half = 0.5 * theta
            tan_h, cos_h = math.tan(half), math.cos(half)
            ev = nn + np.abs(bb) * tan_h
            # e is convex: the least on a move may be where it crosses b = 0
            cross = np.nonzero((bb[:-1] < 0.0) & (bb[1:] > 0.0))[0]
            e_lo, e_hi = min(0.0, float(np.min(ev))), max(0.0, float(np.max(ev)))
            for q in cross:
                f = -bb[q] / (bb[q + 1] - bb[q])
                e_lo = min(e_lo, float(nn[q] + f * (nn[q + 1] - nn[q])))
            band = e_hi - e_lo + (2.0 if outside else 1.0) * p_tol / cos_h
            j_n = float(np.sum(jl * np.abs(nrm)))
            t0 = (band / j_n) ** (1.0 / 3.0)
            a_n = float(np.sum(al * np.abs(nrm))) * t0 * t0 / band
            wt = table_speed(a_n, -bb[0] * tan_h / band, bb[-1] * tan_h / band)
            if not math.isfinite(wt):
                continue
            w = wt * band / t0
            k = i + 1 + int(np.argmin(np.abs(bb[1:-1]))) if gap else i + 1
            caps.append(CornerCap(float(s_v[k]), w / math.sin(half), theta, gap))
    return caps


def time_floor(
    path: Path, machine: MachineConfig, caps: list[CornerCap] | None = None
) -> TimeFloor:
    """The fastest profile along the programmed polyline of ``path`` (smoothing "off") under the
    corner caps, the programmed feed (rapids at their speed), stops where the program makes motion
    rest (:func:`_must_stop`; not at rapids, which LinuxCNC blends) and the machine's tangential
    acceleration, with no jerk limit along the path, dwells added: a floor under any jerk-bounded
    run within P (module docstring)."""
    pts, feed, _, stop, _ = _polyline(path)
    if caps is None:
        caps = corner_caps(path, machine)
    ln = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(ln)])
    vmax = np.minimum(np.concatenate([feed, [0.0]]), np.concatenate([[0.0], feed]))
    vmax[np.concatenate([stop, [True]])] = 0.0
    idx = np.clip(np.searchsorted(s, [c.s for c in caps]), 0, len(s) - 1)
    np.minimum.at(vmax, idx, np.asarray([c.v for c in caps], dtype=float))
    acc = machine.max_accel
    v2 = vmax**2
    for k in range(1, len(s)):  # forward, then backward: v² grows by at most 2A·ds
        v2[k] = min(v2[k], v2[k - 1] + 2.0 * acc * ln[k - 1])
    for k in range(len(s) - 2, -1, -1):
        v2[k] = min(v2[k], v2[k + 1] + 2.0 * acc * ln[k])
    v = np.sqrt(v2)
    t = sum(_move_time(ln[k], v[k], v[k + 1], feed[k], acc) for k in range(len(ln)))
    t += sum(j.dwell_s for j in path.junctions) + path.start_dwell_s + path.end_dwell_s
    return TimeFloor(float(t), caps, s, v)


def _move_time(length: float, v0: float, v1: float, vf: float, acc: float) -> float:
    """Fastest time over ``length`` from v0 to v1 with |dv/dt| ≤ acc and v ≤ vf (v0, v1 ≤ vf and
    mutually reachable)."""
    if length <= 0.0:
        return 0.0
    vp2 = (v0 * v0 + v1 * v1) / 2.0 + acc * length  # peak of the triangle
    vp = min(math.sqrt(vp2), vf)
    d_up = (vp * vp - v0 * v0) / (2.0 * acc)
    d_dn = (vp * vp - v1 * v1) / (2.0 * acc)
    cruise = max(0.0, length - d_up - d_dn)
    return (vp - v0) / acc + (vp - v1) / acc + cruise / max(vp, 1e-300)


BENCHMARKS: list[Benchmark] = []


@benchmark(BENCHMARKS, "TFSS vs the jerk floor at G64 corners")
def versus_floor(quick: bool) -> list[Figure]:
    """TFSS's machining time (compress, hsc) against the floor of the programmed moves: per-corner
    caps from the band LP, the feed and the tangential acceleration, no jerk along the path."""
    import time

    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_string
    from cnc_emu.planning import get_planner
    from cnc_emu.samples.programs import pocket_program, raster_program

    m = load_machine("hsc")
    group = "TFSS vs the jerk floor at G64 corners (hsc, compress)"
    programs = [("pocket of G1 chords", pocket_program(radius=20.0))]
    if not quick:
        programs.append(("3-D raster surface", raster_program(size=40.0)))
    figs = []
    for label, text in programs:
        prog = parse_string(text, label, m)
        t0 = time.process_time()
        fl = time_floor(Path.from_program(prog, m, smoothing="off"), m)
        cpu = time.process_time() - t0
        prof = get_planner("tfss").plan(Path.from_program(prog, m, smoothing="compress"), m)
        note = f"{len(fl.caps)} corner caps; floor {cpu:.3g} s CPU (band LPs included)"
        figs.append(
            Figure(group, f"{label}: tfss machining time", prof.duration, "s", fl.time_s,
                   "floor", note)
        )  # fmt: skip
    return figs
