"""The jerk-bounded time-optimal feed along a path, as a peer for the planners (`cnc-emu bench`).

toppra, the other peer, bounds feed, chord error and axis acceleration; the axis jerk enters it only
as a velocity bound (the jerk of a constant-speed motion along the curve), so it neither bounds the
jerk of speeding up and slowing down nor knows that each axis has a jerk limit of its own. Here the
whole problem is transcribed and solved by IPOPT (through casadi):

    minimise  Σ 2Δs / (v_i + v_i+1)
    subject to  v_i+1² − v_i² = (a_i + a_i+1)·Δs                      (a linear in s between points)
                0 ≤ v_i ≤ min(feed, √(8δ / (κ T²)), axis max_velocity / |T_k|)
                |C_ss,k v² + T_k a| ≤ A_k                               at every point
                |v (C_sss,k v² + 3 C_ss,k a + T_k da/ds)| ≤ J_k          at both ends and the middle
                                                                        of every interval
                v = a = 0 at both ends,

with T, C_ss, C_sss the arc-length derivatives of the exact curves at points placed densely where
the curve turns (κ) or its curvature changes (√|κ′|), graded towards the path's ends (where
the motion starts from rest, s ∝ t³). Where two segments meet without a common
tangent or curvature, the axis velocity step may take at most one period's jerk (v|ΔT_k| ≤ J_k T²)
and the acceleration step one period's (v²|ΔC_ss,k| ≤ J_k T), as in the planners' corner rule.

The transcription is checked, not trusted: :func:`solution_ratios` evaluates the solution's axis
acceleration and jerk with the exact geometry at points inside every interval, and the benchmark
reports those ratios beside the time. Nothing here uses the planners' code.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from cnc_emu.bench.figures import Benchmark, Figure, benchmark
from cnc_emu.config import MachineConfig, load_machine
from cnc_emu.geometry import Path, PathSegment, SegmentKind

BENCHMARKS: list[Benchmark] = []


@dataclass(frozen=True)
class Optimum:
    """IPOPT's solution: traversal time, its points and the exact-geometry check of it."""

    time_s: float
    status: str  # "ok" or IPOPT's return status
    cpu_s: float
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    accel_ratio: float  # largest |axis accel| / limit inside the intervals
    jerk_ratio: float  # largest |axis jerk| / limit inside the intervals
    tan_accel_ratio: float = 0.0  # largest |dv/dt| / the machine's max_accel inside the intervals
    tan_jerk_ratio: float = 0.0  # largest |d²v/dt²| / the machine's max_jerk inside the intervals


def arc_length_derivatives(
    curve, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(σ, C_s, C_ss, C_sss) at parameters u, σ = ‖C′‖ (d/ds = σ⁻¹ d/du), by the chain rule."""
    _, d1, d2, d3 = curve.derivatives(u, 3)
    sig = np.linalg.norm(d1, axis=1)
    sp = np.einsum("ij,ij->i", d1, d2) / sig  # σ′
    spp = (np.einsum("ij,ij->i", d2, d2) + np.einsum("ij,ij->i", d1, d3)) / sig - sp**2 / sig
    c1 = d1 / sig[:, None]
    c2 = d2 / sig[:, None] ** 2 - d1 * (sp / sig**3)[:, None]
    c3 = (
        d3 / sig[:, None] ** 3
        - 3.0 * d2 * (sp / sig**4)[:, None]
        + d1 * ((3.0 * sp**2 - sig * spp) / sig**5)[:, None]
    )
    return sig, c1, c2, c3


@dataclass(frozen=True)
class _Samples:
    s: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    t3: np.ndarray
    feed: np.ndarray
    joints: list[tuple[int, np.ndarray, np.ndarray]]  # (point, ΔT, ΔC_ss) where segments meet


def _sample(path: Path, ds_max: float, turn: float, rest_scale: float) -> _Samples:
    s_all, t1s, t2s, t3s, feeds = [], [], [], [], []
    joints: list[tuple[int, np.ndarray, np.ndarray]] = []
    s0 = 0.0
    for k, seg in enumerate(path.segments):
        c = seg.curve
        u0, u1 = c.interval
        length = float(c.length)
        uf = np.linspace(u0, u1, max(64, int(length / ds_max * 8)))
        sf, _, c2f, c3f = arc_length_derivatives(c, uf)
        kap, dk = np.linalg.norm(c2f, axis=1), np.linalg.norm(c3f, axis=1)
        sl = np.concatenate([[0.0], np.cumsum(0.5 * (sf[1:] + sf[:-1]) * np.diff(uf))])
        rho = np.minimum(1.0 / ds_max + (kap + np.sqrt(dk)) / turn, 40.0 / ds_max)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(sl))])
        n = max(6, int(np.ceil(cum[-1])) + 1)
        at = np.interp(np.linspace(0.0, cum[-1], n), cum, sl) * (length / sl[-1])
        # rest at the path's ends: s grows as t³ there, so grade the points towards them over the
        # distance of a jerk phase, A³/J² (geometric, 15 % apart: v changes little between two)
        grade = min(0.5 * length, max(ds_max, rest_scale)) * 0.85 ** np.arange(80)
        if k == 0:
            at = np.union1d(at, grade)
        if k == len(path.segments) - 1:
            at = np.union1d(at, length - grade)
        _, c1, c2, c3 = arc_length_derivatives(c, np.asarray(c.u_at_length(at), dtype=float))
        ss = s0 + at
        if k > 0:
            joints.append((len(s_all) - 1, c1[0] - t1s[-1], c2[0] - t2s[-1]))
            ss, c1, c2, c3 = ss[1:], c1[1:], c2[1:], c3[1:]
        s_all.extend(ss)
        t1s.extend(c1)
        t2s.extend(c2)
        t3s.extend(c3)
        feeds.extend([seg.feed] * len(ss))
        s0 += length
    arr = [np.asarray(x, dtype=float) for x in (s_all, t1s, t2s, t3s, feeds)]
    return _Samples(*arr, joints)


def _speed_caps(sm: _Samples, machine: MachineConfig) -> np.ndarray:
    kap = np.linalg.norm(sm.t2, axis=1)
    chord = 8.0 * machine.chord_tolerance / machine.period**2
    vel = np.asarray(machine.axis_array("max_velocity"), dtype=float)
    jl = np.asarray(machine.axis_array("max_jerk"), dtype=float)
    with np.errstate(divide="ignore"):
        cap = np.minimum(sm.feed, machine.max_feed)
        cap = np.minimum(cap, np.sqrt(chord / np.maximum(kap, 1e-300)))
        cap = np.minimum(cap, np.min(vel / np.maximum(np.abs(sm.t1), 1e-300), axis=1))
        for i, d_t, d_c in sm.joints:
            if np.max(np.abs(d_t)) > 1e-9:
                cap[i] = min(cap[i], np.min(jl * machine.period**2 / np.abs(d_t)))
            if np.max(np.abs(d_c)) > 1e-9:
                cap[i] = min(cap[i], np.sqrt(np.min(jl * machine.period / np.abs(d_c))))
    cap[0] = cap[-1] = 0.0
    return cap


def jerk_optimum(
    path: Path,
    machine: MachineConfig,
    ds_max: float = 0.2,
    turn: float = 0.02,
    tangential: bool = False,
) -> Optimum:
    """Minimum rest-to-rest traversal time of ``path`` under feed, chord error, axis velocity,
    axis acceleration and axis jerk (IPOPT on the transcription above, ``ds_max`` mm between
    points at most and one point per ``turn`` rad of turning).

    ``tangential``: also bound the tangential acceleration |dv/dt| = |a| by the machine's
    ``max_accel`` and the tangential jerk |d²v/dt²| = |v da/ds| by its ``max_jerk``, at the same
    points as the axis jerk, as TFSS's stage two does (and LinuxCNC's TRAJ
    MAX_LINEAR_ACCELERATION for the acceleration). Without it a diagonal move may use up to √2
    (√3 in space) times the machine's tangential acceleration."""
    import casadi as ca

    from cnc_emu.planning.pipeline import axis_jerk_bounded

    if not axis_jerk_bounded(machine):
        raise ValueError("the jerk-bounded optimum needs [planning] jerk = 'axis'")
    a_lo = float(np.min(machine.axis_array("max_accel")))
    sm = _sample(path, ds_max, turn, a_lo**3 / float(np.min(machine.axis_array("max_jerk"))) ** 2)
    n, ds = len(sm.s), np.diff(sm.s)
    al = np.asarray(machine.axis_array("max_accel"), dtype=float)
    jl = np.asarray(machine.axis_array("max_jerk"), dtype=float)
    cap = _speed_caps(sm, machine)
    opti = ca.Opti()
    v, a = opti.variable(n), opti.variable(n)
    opti.subject_to(opti.bounded(0.0, v, cap))
    opti.subject_to(v[1:] ** 2 - v[:-1] ** 2 == (a[1:] + a[:-1]) * ds)
    opti.subject_to(a[0] == 0)
    opti.subject_to(a[-1] == 0)
    slope = (a[1:] - a[:-1]) / ds
    a_mid = 0.5 * (a[1:] + a[:-1])
    b_mid = v[:-1] ** 2 + (0.5 * a[:-1] + 0.125 * (a[1:] - a[:-1])) * ds
    v_mid = ca.sqrt(ca.fmax(b_mid, 0.0) + 1e-12)
    for k in range(3):
        t1, t2, t3 = sm.t1[:, k], sm.t2[:, k], sm.t3[:, k]
        if np.all(np.abs(t1) < 1e-12) and np.all(np.abs(t2) < 1e-12):
            continue  # an axis that does not move
        opti.subject_to(opti.bounded(-al[k], t2 * v**2 + t1 * a, al[k]))
        mid = [0.5 * (x[1:] + x[:-1]) for x in (t1, t2, t3)]
        for vv, aa, c1, c2, c3 in (
            (v[:-1], a[:-1], t1[:-1], t2[:-1], t3[:-1]),
            (v[1:], a[1:], t1[1:], t2[1:], t3[1:]),
            (v_mid, a_mid, *mid),
        ):
            jerk = vv * (c3 * vv**2 + 3 * c2 * aa + c1 * slope)
            opti.subject_to(opti.bounded(-jl[k], jerk, jl[k]))
    if tangential:
        opti.subject_to(opti.bounded(-machine.max_accel, a, machine.max_accel))
        for vv in (v[:-1], v[1:], v_mid):
            opti.subject_to(opti.bounded(-machine.max_jerk, vv * slope, machine.max_jerk))
    opti.minimize(ca.sum1(2 * ds / (v[1:] + v[:-1] + 1e-6)))
    opti.set_initial(v, 0.5 * cap)
    opti.set_initial(a, 0.0)
    opts = {"print_level": 0, "sb": "yes", "max_iter": 3000, "tol": 1e-8, "acceptable_tol": 1e-6}
    opti.solver("ipopt", {"print_time": False}, opts)
    t0 = time.process_time()
    try:
        sol = opti.solve()
        vs, as_, status = np.asarray(sol.value(v)), np.asarray(sol.value(a)), "ok"
    except RuntimeError:
        vs, as_ = np.asarray(opti.debug.value(v)), np.asarray(opti.debug.value(a))
        status = str(opti.debug.stats()["return_status"])
    cpu = time.process_time() - t0
    vs = np.maximum(vs, 0.0)
    t = float(np.sum(2 * ds / np.maximum(vs[1:] + vs[:-1], 1e-300)))
    ra, rj = solution_ratios(path, machine, sm.s, vs, as_)
    ta, tj = tangential_ratios(machine, sm.s, vs, as_)
    return Optimum(t, status, cpu, sm.s, vs, as_, ra, rj, ta, tj)


def tangential_ratios(
    machine: MachineConfig, s: np.ndarray, v: np.ndarray, a: np.ndarray, sub: int = 8
) -> tuple[float, float]:
    """Largest |dv/dt| / the machine's ``max_accel`` and |d²v/dt²| / its ``max_jerk`` of a feed
    profile given at points (s, v, a), a linear in s between them, at ``sub`` points inside every
    interval (d²v/dt² = v·da/ds)."""
    f = (np.arange(sub) + 0.5) / sub
    ds, da = np.diff(s)[:, None], np.diff(a)[:, None]
    aa = a[:-1, None] + da * f
    bb = v[:-1, None] ** 2 + 2 * (a[:-1, None] * ds * f + 0.5 * da * ds * f**2)
    jj = np.sqrt(np.maximum(bb, 0.0)) * (da / ds)
    return float(np.max(np.abs(aa))) / machine.max_accel, float(
        np.max(np.abs(jj))
    ) / machine.max_jerk


def solution_ratios(
    path: Path, machine: MachineConfig, s: np.ndarray, v: np.ndarray, a: np.ndarray, sub: int = 8
) -> tuple[float, float]:
    """Largest axis |accel| / limit and |jerk| / limit of a feed profile given at points (s, v, a)
    with a linear in s between them (so v² is quadratic), evaluated with the exact geometry at
    ``sub`` points inside every interval."""
    al = np.asarray(machine.axis_array("max_accel"), dtype=float)
    jl = np.asarray(machine.axis_array("max_jerk"), dtype=float)
    starts = np.concatenate([[0.0], np.cumsum([seg.curve.length for seg in path.segments])])
    f = (np.arange(sub) + 0.5) / sub
    ds, da = np.diff(s)[:, None], np.diff(a)[:, None]
    ss = (s[:-1, None] + ds * f).ravel()
    aa = (a[:-1, None] + da * f).ravel()
    bb = (v[:-1, None] ** 2 + 2 * (a[:-1, None] * ds * f + 0.5 * da * ds * f**2)).ravel()
    slope = np.repeat(da[:, 0] / ds[:, 0], sub)
    vv = np.sqrt(np.maximum(bb, 0.0))
    seg = np.clip(np.searchsorted(starts, ss, side="right") - 1, 0, len(path.segments) - 1)
    worst_a = worst_j = 0.0
    for k in np.unique(seg):
        sel = seg == k
        c = path.segments[k].curve
        _, c1, c2, c3 = arc_length_derivatives(c, np.asarray(c.u_at_length(ss[sel] - starts[k])))
        w, x = vv[sel, None], aa[sel, None]
        acc = c2 * w**2 + c1 * x
        jerk = w * (c3 * w**2 + 3 * c2 * x + c1 * slope[sel, None])
        worst_a = max(worst_a, float(np.max(np.abs(acc) / al)))
        worst_j = max(worst_j, float(np.max(np.abs(jerk) / jl)))
    return worst_a, worst_j


def _cases(quick: bool) -> list[tuple[str, object, float, str]]:
    from cnc_emu.samples.curves import heart_curve, pentagram_nurbs, rose_curve

    cases = [
        ("pentagram NURBS (paper-star)", pentagram_nurbs(), 500.0, "paper-star"),
        ("rose, 3 petals (default)", rose_curve(3), 150.0, "default"),
    ]
    if not quick:
        cases.append(("heart (default)", heart_curve(), 150.0, "default"))
    return cases


@benchmark(BENCHMARKS, "TFSS vs the jerk-bounded optimum")
def versus_optimum(quick: bool) -> list[Figure]:
    """Machining time of TFSS and SCD against the jerk-bounded optimum (IPOPT) of the same curve
    and limits, with the optimum's own limit ratios checked on the exact geometry."""
    from cnc_emu.planning import get_planner

    figs = []
    group = "TFSS and SCD vs the jerk-bounded optimum (casadi/IPOPT)"
    for label, curve, feed, machine_name in _cases(quick):
        m = load_machine(machine_name)
        path = Path.from_segments([PathSegment(curve, SegmentKind.FEED, feed, 1)])
        opt = jerk_optimum(path, m, ds_max=0.5 if quick else 0.2)
        note = (
            f"optimum {opt.status}, {len(opt.s)} points, IPOPT {opt.cpu_s:.3g} s CPU; its axis "
            f"accel {opt.accel_ratio:.3f}, jerk {opt.jerk_ratio:.3f} of the limits"
        )
        for planner in ("tfss", "scd"):
            prof = get_planner(planner).plan(path, m)
            figs.append(
                Figure(group, f"{label}: {planner} machining time", prof.duration, "s",
                       opt.time_s, "optimum", note)
            )  # fmt: skip
    return figs


def _dense_slices(quick: bool) -> list[tuple[str, str]]:
    """(label, G-code) of dense G64 programs short enough for IPOPT: a V-carving-like program and
    the opening of LinuxCNC's 3D_Chips.ngc where it is installed (read in place)."""
    from cnc_emu.bench.planning import LINUXCNC_CHIPS
    from cnc_emu.samples.programs import carving_program

    n = 1 if quick else 6
    out = [(f"V-carving-like contours, {n} shapes", carving_program(1, shapes=n))]
    if not quick and LINUXCNC_CHIPS.is_file():
        head = LINUXCNC_CHIPS.read_text().splitlines()[:400]
        out.append(("3D_Chips.ngc, first 400 lines", "\n".join(head + ["M2"]) + "\n"))
    return out


@benchmark(BENCHMARKS, "dense G64 programs vs the jerk-bounded optimum")
def dense_versus_optimum(quick: bool) -> list[Figure]:
    """Machining time of TFSS, SCD and CTE on smoothed dense G64 programs (`hsc`, compress)
    against the jerk-bounded optimum of the same path and axis limits: how much of the gap to a
    jerk-free planner (CTE, like LinuxCNC's) the axis jerk limit itself costs."""
    from cnc_emu.gcode import parse_string
    from cnc_emu.planning import get_planner

    m = load_machine("hsc")
    figs = []
    for label, text in _dense_slices(quick):
        group = f"dense G64 program vs the jerk-bounded optimum: {label}"
        path = Path.from_program(parse_string(text, "<dense>", m), m, smoothing="compress")
        opt = jerk_optimum(path, m, ds_max=0.5 if quick else 0.05)
        note = (
            f"optimum {opt.status}, {len(opt.s)} points, IPOPT {opt.cpu_s:.3g} s CPU; its axis "
            f"accel {opt.accel_ratio:.3f}, jerk {opt.jerk_ratio:.3f} of the limits"
        )
        times = {p: get_planner(p).plan(path, m).duration for p in ("tfss", "scd", "cte")}
        for planner in ("tfss", "scd"):
            figs.append(
                Figure(group, f"{planner} machining time", times[planner], "s", opt.time_s,
                       "optimum", note)
            )  # fmt: skip
        figs.append(
            Figure(group, "jerk-bounded optimum", opt.time_s, "s", times["cte"],
                   "CTE (no jerk limit)", "what the jerk limit itself costs")
        )  # fmt: skip
    return figs
