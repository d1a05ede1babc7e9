"""Benchmarks of the planning stages against their peers (called by `cnc-emu bench`).

* :func:`mttp_vs_toppra`: the MTTP of the pentagram curve in the paper's form (curve parameter m
  on a uniform grid, feed, axis acceleration and chord-error constraints) solved by our reachability
  solver, by the HiGHS LP (RBF transcription and the reachability discretization) and by toppra's
  TOPP-RA with its seidel solver on the same gridpoints, path and limits (toppra gets the
  acceleration constraint in collocation form, like ours, and the feed/chord-error bound as a
  custom constraint on ṁ²).
* :func:`scurve_vs_ruckig`: duration of our 7-phase segment against ruckig's time-optimal 1-DOF
  trajectory for random rest-to-rest and velocity-to-velocity moves, and throughput of both.
* :func:`tfss_vs_toppra`, :func:`planning_rate`, :func:`dense_program_times`: whole planning
  against toppra's MTTP, against the machining time, and on dense G64 programs.

The benchmarks (``(quick) -> list[Figure]``): `mttp`, `tfss_planning`, `planning_time`,
`dense`, `scurve`.
"""

from __future__ import annotations

import time
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from cnc_emu.bench.figures import SEED, Benchmark, Figure, benchmark
from cnc_emu.config import MachineConfig, load_machine
from cnc_emu.geometry import Curve, Nurbs, Path, PathSegment, SegmentKind
from cnc_emu.planning.mttp import MttpProblem, solve_lp, solve_reach, traversal_time
from cnc_emu.planning.scurve import (
    bell_duration,
    bell_durations,
    reachable_peak,
    transition_distance,
)
from cnc_emu.samples.cam import generate_cam_program
from cnc_emu.samples.curves import pentagram_nurbs, trochoid
from cnc_emu.samples.programs import carving_program, pocket_program, raster_program

BENCHMARKS: list[Benchmark] = []  # this module's, in table order


def pentagram_problem(grid_points: int, machine: MachineConfig | None = None) -> MttpProblem:
    """Eq. 14 for the pentagram curve on L uniform interior points of m ∈ [0, 1] plus both ends."""
    return curve_problem(pentagram_nurbs(), grid_points, machine)


def random_curve(seed: int, n_points: int = 9) -> Nurbs:
    """A clamped planar cubic NURBS with random control points (±60 mm), weights and knots:
    curves the planners were not tuned on."""
    rng = np.random.default_rng(seed)
    pts = np.column_stack(
        [rng.uniform(-60, 60, n_points), rng.uniform(-60, 60, n_points), np.zeros(n_points)]
    )
    w = rng.uniform(0.5, 3.0, n_points)
    inner = np.sort(rng.uniform(0.05, 0.95, n_points - 4))
    return Nurbs(3, np.concatenate([np.zeros(4), inner, np.ones(4)]), pts, w)


def curve_problem(c: Curve, grid_points: int, machine: MachineConfig | None = None) -> MttpProblem:
    """Eq. 14 for curve ``c`` on L uniform interior points of its parameter plus both ends."""
    m = machine or load_machine("paper-star")
    u0, u1 = c.interval
    u = np.linspace(u0, u1, grid_points + 2)
    _, d1, d2, _ = c.derivatives(u, 3)
    sp = np.linalg.norm(d1, axis=1)
    cr = np.linalg.norm(np.cross(d1, d2), axis=1)
    mu = 8.0 * m.chord_tolerance / m.period**2
    with np.errstate(divide="ignore"):
        a_chord = np.where(cr > 1e-300, mu * sp / np.maximum(cr, 1e-300), np.inf)
    amax = np.minimum(m.max_feed**2 / sp**2, a_chord)
    a_hi = np.asarray(m.axis_array("max_accel"), dtype=float)
    return MttpProblem(p=u, d1=d1, d2=d2, a_lo=-a_hi, a_hi=a_hi, alpha_max=amax)


def _toppra(prob: MttpProblem, curve: Curve | None = None) -> tuple[float, float]:
    """(solve time [s], traversal time [s]) of toppra/seidel on ``prob`` (of ``curve``, default
    the pentagram curve)."""
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    curve = curve or pentagram_nurbs()
    interval = np.array(curve.interval, dtype=float)

    class _Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, path_positions, order=0):
            s = np.atleast_1d(np.asarray(path_positions, dtype=float))
            out = curve.derivatives(s, max(order, 0))[order]
            return out if np.ndim(path_positions) else out[0]

        @property
        def dof(self):
            return 3

        @property
        def path_interval(self):
            return interval

    grid = prob.p
    bound = prob.alpha_max

    class _AlphaBound(constraint.LinearConstraint):
        """Feed and chord error as a bound on x = ṁ² at the gridpoints."""

        def __init__(self):
            super().__init__()
            self.dof = 3
            self.discretization_type = constraint.DiscretizationType.Collocation

        def compute_constraint_params(self, path, gridpoints):
            xb = np.interp(gridpoints, grid, np.minimum(bound, 1e12))
            return None, None, None, None, None, None, np.column_stack([np.zeros_like(xb), xb])

    alim = np.column_stack([prob.a_lo, prob.a_hi])
    acc = constraint.JointAccelerationConstraint(
        alim, discretization_scheme=constraint.DiscretizationType.Collocation
    )
    path = _Path()
    t0 = time.perf_counter()
    inst = algo.TOPPRA([_AlphaBound(), acc], path, gridpoints=grid, solver_wrapper="seidel")
    out = inst.compute_parameterization(0.0, 0.0)
    dt = time.perf_counter() - t0
    sd = np.asarray(out[1], dtype=float)
    return dt, traversal_time(grid, sd * sd)


def _best_of(fn, repeat: int):
    best, res = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t0)
    return best, res


def mttp_vs_toppra(grid_points: int, repeat: int = 3) -> dict[str, Any]:
    """Solve time and traversal time of reach, LP and toppra on the pentagram curve (best of
    ``repeat``)."""
    prob = pentagram_problem(grid_points)
    t_reach, reach = _best_of(lambda: solve_reach(prob), repeat)
    t_lp, lp = _best_of(lambda: solve_lp(prob, "rbf"), 1)
    t_fd, fd = _best_of(lambda: solve_lp(prob, "fd"), 1)
    out: dict[str, Any] = {
        "grid_points": grid_points,
        "reach_solve_s": t_reach,
        "reach_traversal_s": reach.traversal_time_s,
        "lp_solve_s": t_lp,
        "lp_traversal_s": lp.traversal_time_s,
        "lp_fd_solve_s": t_fd,
        "lp_fd_traversal_s": fd.traversal_time_s,
    }
    best = np.inf
    tt = np.nan
    for _ in range(repeat):
        dt, tt = _toppra(prob)
        best = min(best, dt)
    out["toppra_solve_s"] = best
    out["toppra_traversal_s"] = tt
    out["solve_ratio_reach_over_toppra"] = t_reach / best
    out["traversal_ratio_reach_over_toppra"] = reach.traversal_time_s / tt
    out["solve_ratio_lp_over_toppra"] = t_lp / best
    return out


def scurve_vs_ruckig(n_cases: int, seed: int = 0) -> dict[str, Any]:
    """Duration agreement and throughput of our 7-phase segment against ruckig (1 DOF).

    Ours: the Algorithm-2 peak by vectorized bisection and the closed-form bell duration for all
    cases at once (as the planners use them); ruckig: one ``calculate`` per case.
    """
    import ruckig

    rng = np.random.default_rng(seed)
    am, jm = 2500.0, 50000.0
    v1 = np.where(rng.random(n_cases) < 0.5, 0.0, rng.uniform(0, 400, n_cases))
    v2 = np.where(rng.random(n_cases) < 0.5, 0.0, rng.uniform(0, 400, n_cases))
    vmax = np.maximum(v1, v2) + rng.uniform(1.0, 300.0, n_cases)
    d = transition_distance(v1, v2, am, jm) + rng.uniform(1e-3, 300.0, n_cases)
    t0 = time.perf_counter()
    vp = reachable_peak(v1, v2, d, vmax, am, jm)
    ours = bell_durations(v1, v2, vp, d, am, jm)
    t_ours = time.perf_counter() - t0
    # the piecewise form the planners emit gives the same durations
    k = np.arange(0, n_cases, max(1, n_cases // 200))
    pieces = np.array([bell_duration(v1[i], v2[i], vp[i], d[i], am, jm) for i in k])
    pieces_vs_closed = float(np.max(np.abs(pieces - ours[k])))
    otg = ruckig.Ruckig(1)
    traj = ruckig.Trajectory(1)
    inp = ruckig.InputParameter(1)
    inp.max_acceleration = [am]
    inp.max_jerk = [jm]
    theirs = np.empty(n_cases)
    t0 = time.perf_counter()
    for i in range(n_cases):
        inp.current_position = [0.0]
        inp.current_velocity = [float(v1[i])]
        inp.current_acceleration = [0.0]
        inp.target_position = [float(d[i])]
        inp.target_velocity = [float(v2[i])]
        inp.target_acceleration = [0.0]
        inp.max_velocity = [float(vmax[i])]
        otg.calculate(inp, traj)
        theirs[i] = traj.duration
    t_theirs = time.perf_counter() - t0
    rel = np.abs(ours - theirs) / np.maximum(theirs, 1e-12)
    return {
        "cases": n_cases,
        "seed": seed,
        "max_rel_duration_diff": float(np.max(rel)),
        "mean_rel_duration_diff": float(np.mean(rel)),
        "max_abs_duration_diff_s": float(np.max(np.abs(ours - theirs))),
        "ours_per_s": n_cases / t_ours,
        "ruckig_per_s": n_cases / t_theirs,
        "throughput_ratio": (n_cases / t_ours) / (n_cases / t_theirs),
        "pieces_vs_closed_form_s": pieces_vs_closed,
    }


def tfss_vs_toppra(
    curves: dict[str, Curve], grid_points: int = 252, repeat: int = 3
) -> dict[str, dict[str, float]]:
    """Per curve: full TFSS planning time (grid, stage one, stage two, axis check; best of
    ``repeat``) against toppra's solve of the same curve and limits (feed, chord error, axis
    acceleration) on ``grid_points`` points, and both traversal times."""
    from cnc_emu.planning import get_planner

    m = load_machine("paper-star")
    out: dict[str, dict[str, float]] = {}
    for name, c in curves.items():
        path = Path.from_segments([PathSegment(c, SegmentKind.FEED, m.max_feed, 1)])
        planner = get_planner("tfss")
        t_plan, prof = _best_of(lambda: planner.plan(path, m), repeat)  # noqa: B023
        row = {"tfss_plan_s": t_plan, "tfss_machining_s": prof.duration}
        prob = curve_problem(c, grid_points, m)
        best, tt = np.inf, np.nan
        for _ in range(repeat):
            dt, tt = _toppra(prob, c)
            best = min(best, dt)
        row["toppra_solve_s"] = best
        row["toppra_traversal_s"] = tt
        out[name] = row
    return out


@benchmark(BENCHMARKS, "MTTP vs toppra")
def mttp(quick: bool) -> list[Figure]:
    """MTTP (reachability solver and LP) solve and traversal time against toppra, same grid."""
    figs = []
    for n in (252, 1000):
        d = mttp_vs_toppra(n, repeat=1 if quick else 3)
        group = f"MTTP vs toppra, pentagram NURBS, {n} grid points"
        peer_solve, peer_trav = d["toppra_solve_s"], d["toppra_traversal_s"]
        rows = (("reach", "reachability"), ("lp", "LP (RBF)"), ("lp_fd", "LP (FD)"))
        for key, label in rows:
            solve, trav = d[f"{key}_solve_s"], d[f"{key}_traversal_s"]
            figs.append(Figure(group, f"{label} solve time", solve, "s", peer_solve, "toppra"))
            figs.append(Figure(group, f"{label} traversal time", trav, "s", peer_trav, "toppra"))
    return figs


@benchmark(BENCHMARKS, "TFSS planning vs toppra")
def tfss_planning(quick: bool) -> list[Figure]:
    """Full TFSS planning (grid, both stages, axis check) against toppra's MTTP solve of the same
    curve and limits at 252 points: the pentagram curve and seeded random NURBS it was not tuned
    on."""
    curves = {"pentagram NURBS": pentagram_nurbs()}
    for seed in (1, 2) if quick else (1, 2, 3, 4):
        curves[f"random NURBS {seed}"] = random_curve(seed)
    rows = tfss_vs_toppra(curves, 252, repeat=1 if quick else 3)
    group = "TFSS planning vs toppra MTTP, 252 points"
    figs = []
    for name, d in rows.items():
        peer = d["toppra_solve_s"]
        figs.append(Figure(group, f"{name}: planning time", d["tfss_plan_s"], "s", peer, "toppra"))
        figs.append(
            Figure(group, f"{name}: machining time", d["tfss_machining_s"], "s",
                   d["toppra_traversal_s"], "toppra",
                   "toppra: time-optimal without a jerk bound (a lower bound)")
        )  # fmt: skip
    return figs


LINUXCNC_CHIPS = FsPath("/usr/share/linuxcnc/ncfiles/3D_Chips.ngc")


def planning_rate(
    program: Any, machine: str = "default", smoothing: str | None = None
) -> dict[str, float]:
    """TFSS planning (wall and CPU time) of a whole program against its machining time.

    ``smoothing``: build the whole Path first with this smoothing mode (default: the lazy path
    of ``load_path`` with the machine's own mode, built as the planner reaches it)."""
    from cnc_emu.config import load_machine
    from cnc_emu.controller import load_path
    from cnc_emu.gcode import parse_file
    from cnc_emu.geometry import Path as GPath
    from cnc_emu.planning import get_planner

    m = load_machine(machine)
    if smoothing is None:
        path = load_path(program, m)
    else:
        prog = parse_file(program, m) if isinstance(program, str | FsPath) else program
        path = GPath.from_program(prog, m, smoothing=smoothing)
    c0, w0 = time.process_time(), time.perf_counter()
    prof = get_planner("tfss").plan(path, m)
    return {
        "wall_s": time.perf_counter() - w0,
        "cpu_s": time.process_time() - c0,
        "machining_s": prof.duration,
        "segments": float(len(path.segments)),
    }


@benchmark(BENCHMARKS, "TFSS planning vs machining time")
def planning_time(quick: bool) -> list[Figure]:
    """Planning time against machining time: a dense G1 program (LinuxCNC's 3D_Chips.ngc, read
    in place where installed) and the generated CAM program (lines, arcs, NURBS)."""
    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_string

    group = "TFSS planning time vs machining time"
    figs = []
    programs: list[tuple[str, Any]] = []
    if LINUXCNC_CHIPS.is_file() and not quick:
        programs.append(("3D_Chips.ngc (LinuxCNC, dense G1)", str(LINUXCNC_CHIPS)))
    n = 2_000 if quick else 20_000
    m = load_machine("default")
    cam = parse_string(generate_cam_program(n, SEED), "<cam>", m)
    programs.append((f"CAM program {n} blocks", cam))
    for label, prog in programs:
        d = planning_rate(prog)
        note = f"{int(d['segments'])} segments; CPU {d['cpu_s']:.3g} s"
        figs.append(
            Figure(group, f"{label}: planning time", d["wall_s"], "s", d["machining_s"],
                   "machining time", note)
        )  # fmt: skip
        # issue 11's figure: CPU time (the machine may be shared), aim ≤ 5 % of the machining
        # time (3D_Chips on `hsc` with compression: the group "dense G64 program")
        figs.append(
            Figure(group, f"{label}: planning CPU time", d["cpu_s"], "s", d["machining_s"],
                   "machining time", "aim ≤ 0.05")
        )  # fmt: skip
    return figs


def tfss_vs_scd_cases(quick: bool) -> list[tuple[str, Curve, str, float]]:
    """(name, curve, machine, feed) of the TFSS-against-SCD machining-time group: trochoids
    (gently curved: with δ = 0.1 µm the chord-error bound rises far more slowly than a bell) and
    random NURBS, on `default` at F150 mm/s and on `paper-star` at its max_feed."""
    rng = np.random.default_rng(SEED)
    curves: list[tuple[str, Curve]] = [("trochoid 15/12/5", trochoid(15.0, 12.0, 5))]
    for _ in range(1 if quick else 4):
        a, b, k = float(rng.uniform(10, 25)), float(rng.uniform(2, 9)), int(rng.integers(3, 7))
        curves.append((f"trochoid {a:.1f}/{b:.1f}/{k}", trochoid(a, b, k)))
    curves += [(f"random NURBS {s}", random_curve(s)) for s in range(1, 2 if quick else 5)]
    return [
        (name, c, mach, feed)
        for name, c in curves
        for mach, feed in (("default", 150.0), ("paper-star", 500.0))
    ]


@benchmark(BENCHMARKS, "TFSS vs SCD machining time")
def tfss_vs_scd(quick: bool) -> list[Figure]:
    """Machining time of TFSS against SCD (the paper's baseline) on single curves: the paper's
    claim is that TFSS is faster; a ratio above 1 is a curve where it is not."""
    from cnc_emu.planning import get_planner

    group = "TFSS vs SCD machining time (single curves)"
    figs = []
    for name, curve, mach, feed in tfss_vs_scd_cases(quick):
        m = load_machine(mach)
        path = Path.from_segments([PathSegment(curve, SegmentKind.FEED, feed, 1)])
        t = get_planner("tfss").plan(path, m).duration
        t_scd = get_planner("scd").plan(path, m).duration
        figs.append(Figure(group, f"{name}, {mach}", t, "s", t_scd, "SCD"))
    return figs


@benchmark(BENCHMARKS, "7-phase segment vs ruckig")
def scurve(quick: bool) -> list[Figure]:
    """7-phase segment duration and throughput against ruckig on random boundary conditions."""
    n = 2_000 if quick else 20_000
    d = scurve_vs_ruckig(n, SEED)
    group = f"7-phase segment vs ruckig, {n} random cases"
    diff, ours, peer = d["max_abs_duration_diff_s"], d["ours_per_s"], d["ruckig_per_s"]
    note = f"max relative difference {d['max_rel_duration_diff']:.2g}"
    return [
        Figure(group, "max |duration − ruckig duration|", diff, "s", note=note),
        Figure(group, "segments/s", ours, "", peer, "ruckig"),
    ]


def dense_program_times(
    text: str, machine: str = "hsc"
) -> list[tuple[str, str, float, float, float, float]]:
    """(smoothing, planner, machining time, path + planning wall time, planning CPU time, path
    CPU time) of one G-code program (CPU: ``time.process_time``)."""
    from cnc_emu.config import load_machine
    from cnc_emu.gcode import parse_string
    from cnc_emu.geometry import Path as GPath
    from cnc_emu.planning import get_planner

    m = load_machine(machine)
    prog = parse_string(text, "<dense>", m)
    out = []
    for smoothing in ("compress", "blend", "off"):
        t0, c0 = time.perf_counter(), time.process_time()
        path = GPath.from_program(prog, m, smoothing=smoothing)
        t_path, c_path = time.perf_counter() - t0, time.process_time() - c0
        for planner in ("tfss", "scd", "cte"):
            t0, c0 = time.perf_counter(), time.process_time()
            prof = get_planner(planner).plan(path, m)
            wall, cpu = t_path + time.perf_counter() - t0, time.process_time() - c0
            out.append((smoothing, planner, prof.duration, wall, cpu, c_path))
    return out


@benchmark(BENCHMARKS, "dense G64 programs")
def dense(quick: bool) -> list[Figure]:
    """Dense G1 programs under G64 on the `hsc` machine: machining time per planner and
    smoothing mode, against the same planner with smoothing off; path and planning time beside."""
    programs = [
        ("pocket (G1 chords)", pocket_program(radius=8.0 if quick else 20.0)),
        ("raster surface", raster_program(size=12.0 if quick else 40.0)),
        ("V-carving-like contours", carving_program(1, shapes=4 if quick else 30)),
    ]
    if LINUXCNC_CHIPS.is_file() and not quick:
        programs.append(("3D_Chips.ngc", LINUXCNC_CHIPS.read_text()))
    figs = []
    for label, text in programs:
        rows = dense_program_times(text)
        off = {p: t for s, p, t, *_ in rows if s == "off"}
        group = f"dense G64 program: {label}"
        for smoothing, planner, t, t_plan, _, _ in rows:
            figs.append(
                Figure(
                    group,
                    f"{planner}, smoothing {smoothing}: machining time",
                    t,
                    "s",
                    None if smoothing == "off" else off[planner],
                    "" if smoothing == "off" else f"{planner}, smoothing off",
                    f"path + planning {t_plan:.3g} s",
                )
            )
        # issue 11: TFSS planning (CPU) against the machining time, aim ≤ 5 %
        for smoothing, planner, t, _, cpu, c_path in rows:
            if planner == "tfss" and smoothing == "compress":
                figs.append(
                    Figure(group, "tfss, smoothing compress: planning CPU time", cpu, "s", t,
                           "machining time",
                           f"aim ≤ 0.05; path build {c_path:.3g} s CPU, not included")
                )  # fmt: skip
    return figs
