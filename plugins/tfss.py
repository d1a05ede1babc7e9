"""TFSS: the paper's two-stage feedrate scheduling (MTTP bound, then JMEI bells).

Stage-one solvers (``mttp=``): "reach" (default) the exact reachability passes; "lp" HiGHS on
the same discretization (same result, slower); "lp-rbf" HiGHS on the paper's radial-basis
transcription (Eq. 19–25), projected onto the discretized constraints. On the planner's
adaptive arc-length grid the RBF solution has ripples that become extra corners, so "lp-rbf"
plans slower profiles; on the paper's uniform parameter grid it agrees with "reach" within
0.2 % (see ``cnc_emu.bench.planning``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from cnc_emu.config import MachineConfig
from cnc_emu.errors import PlanningError
from cnc_emu.planning.grid import PathGrid
from cnc_emu.planning.mttp import MttpProblem, ReachPrep, prepare_reach, solve_lp, solve_reach
from cnc_emu.planning.pipeline import Shares, StageOne, StageOneFn, WindowStats
from cnc_emu.planning.staged import StagedPlanner, StageOneStrategy

MTTP_SOLVERS = ("reach", "lp", "lp-rbf")
# TFSS knows the geometry and the stage-one bound along the path: stage two uses each span's
# exact axis room (pipeline.axis_room), at least 0.9 A and 0.55 J of the smallest axis limits,
# passes the minima of the bound the feed cannot reach (jmei.passed_corners), and follows a
# slowly varying bound with one gentler bell instead of a staircase (jmei.relax_staircases)
TFSS_SHARES = Shares(
    accel=0.9, tan_jerk=0.55, geo_jerk=0.75, exact=True, pass_dips=True, relax=True
)


def mttp_problem(
    grid: PathGrid, machine: MachineConfig, alpha_start: float, vmax: np.ndarray
) -> MttpProblem:
    """Eq. 14 on the grid, parameter = arc length (so α = v², C' = T, C'' = κN)."""
    a_hi = np.asarray(machine.axis_array("max_accel"), dtype=float)
    return MttpProblem(
        p=grid.s,
        d1=grid.t1,
        d2=grid.t2,
        a_lo=-a_hi,
        a_hi=a_hi,
        alpha_max=vmax**2,
        alpha_start=min(alpha_start, float(vmax[0]) ** 2),
        alpha_end=0.0,
    )


def mttp_stage_one(solver: str = "reach") -> StageOneFn:
    """Stage one of TFSS with the given MTTP solver."""
    if solver not in MTTP_SOLVERS:
        raise PlanningError(f"unknown MTTP solver {solver!r} (known: {', '.join(MTTP_SOLVERS)})")

    # the α-independent part of the reachability passes of the last grid: the axis check solves
    # the same grid again with lowered caps
    last: list[tuple[PathGrid, MachineConfig, ReachPrep]] = []

    def run(grid: PathGrid, machine: MachineConfig, alpha_start: float, vmax: np.ndarray):
        prob = mttp_problem(grid, machine, alpha_start, vmax)
        if solver == "reach":
            if not (last and last[0][0] is grid and last[0][1] is machine):
                last[:] = [(grid, machine, prepare_reach(prob))]
            sol = solve_reach(prob, last[0][2])
            alpha = sol.alpha
        elif solver == "lp":
            # HiGHS on the same discretization as the reachability passes (Eq. 14, Eq. 17)
            sol = solve_lp(prob, "fd")
            alpha = np.clip(sol.alpha, 0.0, None)
        else:
            sol = solve_lp(prob, "rbf")
            # the RBF solution holds at the grid points only and has ripples where the Gaussian
            # basis cannot follow a kink of the optimum; dips more than 10 % below the exact
            # optimum are treated as ripples, then the result is projected onto the discretized
            # constraint set (the reachability passes with α ≤ α_lp) so stage two gets a
            # feasible bound
            exact = solve_reach(prob).alpha
            cap = np.minimum(prob.alpha_max, np.maximum(sol.alpha, 0.81 * exact))
            alpha = solve_reach(replace(prob, alpha_max=cap)).alpha
        alpha = np.minimum(alpha, prob.alpha_max)
        return StageOne(np.sqrt(np.maximum(alpha, 0.0)), sol.traversal_time_s, sol.solve_time_s)

    return run


class TfssPlanner(StagedPlanner):
    """Two-stage feed scheduling (paper): MTTP minimum-time bound, then JMEI jerk-limited bells."""

    name = "tfss"
    description = (
        "Two-stage feed scheduling (paper): MTTP minimum-time bound, then JMEI jerk-limited bells"
    )

    def __init__(
        self,
        mttp: str = "reach",
        window_factor: float = 4.0,
        shares: Shares | None = None,
        merge: str = "scan",
    ) -> None:
        """``merge``: "scan" (default: only the higher corner of a severe overlap is lowered, to
        the speed reachable from the other) or "paper" (Algorithm 1: both take the lower speed,
        re-evaluated backwards, which can lower a whole run of corners to the slowest one, so
        that raising a limit can make the plan slower)."""
        if mttp not in MTTP_SOLVERS:
            raise PlanningError(f"unknown MTTP solver {mttp!r} (known: {', '.join(MTTP_SOLVERS)})")
        super().__init__(window_factor, shares or TFSS_SHARES, merge)
        self.mttp = mttp

    def stage_one(self) -> StageOneStrategy:
        solver = self.mttp

        def stats(ws: WindowStats) -> dict:
            return {
                "corners_added": ws.corners_added,
                "mttp_time_s": ws.mttp_time_s,
                "mttp_solver": solver,
                "mttp_solve_s": ws.stage_one_solve_s,
            }

        return StageOneStrategy(mttp_stage_one(solver), stats)


class TfssPaperPlanner(TfssPlanner):
    """TFSS with the paper's Algorithm 1 corner merge (``merge="paper"``), for `compare`."""

    name = "tfss-paper"
    description = "TFSS with the paper's Algorithm 1 corner merge (not monotone in the limits)"

    def __init__(
        self, mttp: str = "reach", window_factor: float = 4.0, shares: Shares | None = None
    ) -> None:
        super().__init__(mttp, window_factor, shares, merge="paper")
