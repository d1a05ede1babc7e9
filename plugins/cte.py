"""CTE: confined tracking error (the paper's reference [13], Guo et al.): the LP profile itself.

Stage one without chord error and jerk: feed limit, axis acceleration limit and an axis
tracking-error limit, solved as a linear program (HiGHS via ``scipy.optimize.linprog``) on the
grid, and used directly as the profile: the feed squared is linear in s on each grid interval, so
each interval is one piece of constant acceleration (the acceleration jumps between pieces, so
the axis jerk is not bounded — as in the paper's Fig. 5e).

Tracking-error model (from ``machine.drives``): position gain Kp = ``kp`` or 2π·``bandwidth_hz``;
with velocity feedforward k_v the following error of a P position loop is about
e ≈ (1 − k_v)·|v_k|/Kp + |a_k|/Kp². With k_v = 1 this bounds the axis acceleration by
e_max·Kp²; with k_v < 1 half the budget goes to each term (a velocity and an acceleration bound).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from cnc_emu.config import MachineConfig
from cnc_emu.geometry import Path
from cnc_emu.planning.base import Planner, join_chunks
from cnc_emu.planning.grid import build_grid
from cnc_emu.planning.mttp import MttpProblem, solve_lp
from cnc_emu.planning.pipeline import _dwell, _runs
from cnc_emu.planning.profile import FeedProfile


def position_gain(machine: MachineConfig) -> float:
    """Kp [1/s] of the emulated drives' position loop."""
    d = machine.drives
    return d.kp if d.kp > 0 else 2.0 * math.pi * d.bandwidth_hz


def tracking_limits(machine: MachineConfig) -> tuple[np.ndarray, float]:
    """(axis acceleration bounds [mm/s²] (3,), axis velocity bound [mm/s]) from the error model."""
    kp = position_gain(machine)
    e = machine.tracking_error
    kv = machine.drives.velocity_feedforward
    a_ax = np.asarray(machine.axis_array("max_accel"), dtype=float)
    if kv >= 1.0:
        return np.minimum(a_ax, e * kp * kp), math.inf
    return np.minimum(a_ax, 0.5 * e * kp * kp), 0.5 * e * kp / (1.0 - kv)


def lp_profile(s: np.ndarray, v: np.ndarray) -> FeedProfile:
    """Constant acceleration on each interval (v² linear in s)."""
    ds = np.diff(s)
    den = v[:-1] + v[1:]
    keep = den > 0
    dt = np.where(keep, 2.0 * ds / np.where(keep, den, 1.0), 0.0)
    a = np.where(keep, (v[1:] ** 2 - v[:-1] ** 2) / np.where(keep, 2.0 * ds, 1.0), 0.0)
    sel = np.flatnonzero(keep & (dt > 1e-12))
    t = np.concatenate(([0.0], np.cumsum(dt[sel])))
    ss = np.concatenate((s[:1], s[sel + 1]))
    vv = np.concatenate((v[:1], v[sel + 1]))
    return FeedProfile(t=t, s=ss, v=vv, a=a[sel], j=np.zeros(len(sel)))


class CtePlanner(Planner):
    """Confined tracking error (ref. [13]): LP with feed, axis accel and tracking-error limits."""

    name = "cte"
    description = "Confined tracking error (paper ref. [13]): LP feed/accel/tracking, no jerk"

    def _plan(self, path: Path, machine: MachineConfig) -> FeedProfile:
        t0 = time.perf_counter()
        a_lim, v_lim = tracking_limits(machine)
        chunks: list[FeedProfile] = []
        solve = 0.0
        if path.start_dwell_s > 0:
            chunks.append(_dwell(0.0, path.start_dwell_s))
        for a, b in _runs(path):
            grid = build_grid(path, machine, a, b, limits=False)
            vmax = grid.vmax.copy()
            t1 = np.abs(grid.t1)
            with np.errstate(divide="ignore"):
                v_track = np.min(np.where(t1 > 1e-12, v_lim / t1, np.inf), axis=1)
            vmax = np.minimum(vmax, v_track)
            prob = MttpProblem(
                p=grid.s, d1=grid.t1, d2=grid.t2, a_lo=-a_lim, a_hi=a_lim, alpha_max=vmax**2
            )
            sol = solve_lp(prob, "fd")
            solve += sol.solve_time_s
            v = np.sqrt(np.clip(sol.alpha, 0.0, vmax**2))
            v[0] = v[-1] = 0.0
            chunks.append(dataclasses.replace(lp_profile(grid.s, v), bound_s=grid.s, bound_v=v))
            dwell = path.junctions[b].dwell_s if b < len(path.junctions) else path.end_dwell_s
            if dwell > 0:
                chunks.append(_dwell(float(path.s_start[b + 1]), dwell))
        return join_chunks(
            chunks,
            stats={
                "corners": 0,
                "corners_merged": 0,
                "mttp_time_s": sum(c.duration for c in chunks),
                "mttp_solve_s": solve,
                "planning_time_s": time.perf_counter() - t0,
                "kp": position_gain(machine),
                "accel_limit": a_lim.tolist(),
            },
        )
