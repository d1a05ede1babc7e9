"""Independent references for whole plans (not a test module).

Nothing here comes from the planners: the curve's arc-length derivatives are derived from its
parameter derivatives by the chain rule (`cnc_emu.bench.optimum.arc_length_derivatives`, the
jerk-bounded optimum's), the bounds are the machine's limits as
documented (feed, chord error, axis acceleration, the v³ axis-jerk terms) and the time-optimal
problems are solved by toppra (second order: feed and acceleration) and ruckig (one axis,
jerk-limited).
"""

from __future__ import annotations

import numpy as np

from cnc_emu.bench.optimum import arc_length_derivatives
from cnc_emu.config import MachineConfig


def toppra_time(
    curve,
    feed: float,
    machine: MachineConfig,
    points: int = 2000,
    *,
    chord_share: float = 1.0,
    axis_jerk_share: float | None = None,
    curve_jerk: float | None = None,
) -> float:
    """Minimum traversal time of ``curve`` rest to rest by toppra (seidel, collocation).

    Always: feed, chord error κv² ≤ chord_share·8δ/T² and the axis accelerations. Optionally the
    v³ axis-jerk terms |C_sss,k|·v³ ≤ axis_jerk_share·J_k (what the bound-based planners' stage
    one uses) or the curve-jerk bound v³(|κ′| + κ²) ≤ curve_jerk (the jerk of a constant-speed
    motion along the curve).
    """
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    toppra.setup_logging("WARNING")
    u0, u1 = curve.interval
    u = np.linspace(u0, u1, points)
    sig, _, c2, c3 = arc_length_derivatives(curve, u)
    kap = np.linalg.norm(c2, axis=1)
    mu = chord_share * 8.0 * machine.chord_tolerance / machine.period**2
    v2 = np.full(points, float(feed) ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        v2 = np.minimum(v2, np.where(kap > 0, mu / kap, np.inf))
        if axis_jerk_share is not None:
            r = np.max(np.abs(c3) / np.asarray(machine.axis_array("max_jerk")), axis=1)
            v2 = np.minimum(v2, np.where(r > 0, (axis_jerk_share / r) ** (2 / 3), np.inf))
        if curve_jerk is not None:
            dk = np.abs(np.einsum("ij,ij->i", c2, c3)) / np.maximum(kap, 1e-300)  # |κ′|
            g = dk + kap**2
            v2 = np.minimum(v2, np.where(g > 0, (curve_jerk / g) ** (2 / 3), np.inf))
    x_hi = np.minimum(v2 / sig**2, 1e15)  # bound on u̇²

    class _Curve(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, q, order=0):
            out = curve.derivatives(np.atleast_1d(np.asarray(q, dtype=float)), max(order, 0))
            return out[order] if np.ndim(q) else out[order][0]

        @property
        def dof(self):
            return 3

        @property
        def path_interval(self):
            return np.array([u0, u1])

    class _Bound(constraint.LinearConstraint):
        def __init__(self):
            super().__init__()
            self.dof = 3
            self.discretization_type = constraint.DiscretizationType.Collocation

        def compute_constraint_params(self, path, gridpoints):
            xb = np.interp(gridpoints, u, x_hi)
            return None, None, None, None, None, None, np.column_stack([0 * xb, xb])

    al = np.asarray(machine.axis_array("max_accel"), dtype=float)
    acc = constraint.JointAccelerationConstraint(
        np.column_stack([-al, al]), discretization_scheme=constraint.DiscretizationType.Collocation
    )
    inst = algo.TOPPRA([_Bound(), acc], _Curve(), gridpoints=u, solver_wrapper="seidel")
    ud = np.asarray(inst.compute_parameterization(0.0, 0.0)[1], dtype=float)
    if not np.all(np.isfinite(ud)):
        raise RuntimeError("toppra found no parameterization")
    # u̇ linear in time between gridpoints (constant ü): Δt = 2Δu / (u̇_i + u̇_i+1)
    return float(np.sum(2.0 * np.diff(u) / (ud[:-1] + ud[1:])))


def ruckig_time(distance: float, v_max: float, a_max: float, j_max: float) -> float:
    """ruckig's time-optimal rest-to-rest duration of one axis over ``distance``."""
    import ruckig

    inp = ruckig.InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position = [float(distance)]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [float(v_max)]
    inp.max_acceleration = [float(a_max)]
    inp.max_jerk = [float(j_max)]
    traj = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, traj)
    return float(traj.duration)
