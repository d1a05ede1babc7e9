"""Stage one of TFSS: the minimum-time trajectory planning (MTTP) problem on a grid (paper §2–3).

Variables on the path parameter p (the curve parameter m of the paper, or arc length):
α = ṗ², β = p̈, α' = 2β (Eq. 13, 15). Constraints at every grid point (Eq. 14):

    0 ≤ α ≤ α_max(p)                    feed ‖C'‖²α ≤ v_F², chord error |C'×C''|/‖C'‖·α ≤ μ
                                        and any further pointwise bound (axis jerk, junctions)
    a_lo ≤ C''(p)·α + C'(p)·β ≤ a_hi    every programmed axis

Two solvers for the same constraint set:

* :func:`solve_reach` — exact for the discretization used by TOPP-RA (β constant on each grid
  interval, α_{i+1} = α_i + 2Δ_i β_i, constraints at the interval start): a backward pass computes
  the largest controllable α at each point, a forward pass the largest reachable one. The result
  is the pointwise-maximal feasible α, the optimum of Eq. 16 and Eq. 17 alike (Theorem 1).
* :func:`solve_lp` — HiGHS through ``scipy.optimize.linprog`` on sparse matrices, either the
  paper's radial-basis-function transcription (Eq. 19–25, ``transcription="rbf"``) or the same
  forward-difference discretization as the reachability solver (``transcription="fd"``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from cnc_emu.errors import InfeasibleError, PlanningError
from cnc_emu.planning import jit

BIG = 1e15  # α bounds above this are treated as absent in the LP


@dataclass(frozen=True, slots=True)
class MttpProblem:
    """The discretized MTTP constraint set."""

    p: np.ndarray  # (L,) grid of the path parameter, strictly increasing
    d1: np.ndarray  # (L, 3) C'(p)
    d2: np.ndarray  # (L, 3) C''(p)
    a_lo: np.ndarray  # (3,) [mm/s²] axis acceleration lower bounds (−inf: unconstrained)
    a_hi: np.ndarray  # (3,) [mm/s²] upper bounds (+inf: unconstrained)
    alpha_max: np.ndarray  # (L,) pointwise upper bound on α
    alpha_start: float = 0.0  # α at p[0]
    alpha_end: float = 0.0  # α at p[-1]

    @property
    def size(self) -> int:
        return len(self.p)


@dataclass(frozen=True, slots=True)
class MttpSolution:
    """α on the grid and the traversal time it implies."""

    p: np.ndarray  # (L,)
    alpha: np.ndarray  # (L,)
    traversal_time_s: float  # [s]
    solve_time_s: float  # [s] wall time of the solver alone
    solver: str


def traversal_time(p: np.ndarray, alpha: np.ndarray) -> float:
    """Time to traverse the grid with α linear in p on each interval: Σ 2Δp / (√α_i + √α_{i+1})."""
    r = np.sqrt(np.maximum(alpha, 0.0))
    den = r[:-1] + r[1:]
    if np.any(den <= 0.0):
        return float("inf")
    return float(np.sum(2.0 * np.diff(p) / den))


def _control_bounds(prob: MttpProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """β bounds at each point as affine functions of α: β ≥ cl + el·α, β ≤ cu + eu·α.

    Returns (cl, el, cu, eu), each (L, 3); rows of axes that do not bound β hold ∓inf / 0.
    Axes with C'_k = 0 give pure α bounds, folded into the caller's α_max via :func:`_alpha_static`.
    """
    d1, d2 = prob.d1, prob.d2
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(np.abs(d1) > 1e-12, 1.0 / d1, 0.0)
    pos = inv > 0
    neg = inv < 0
    # d2 α + d1 β ∈ [lo, hi] → β ∈ [(lo − d2 α)/d1, (hi − d2 α)/d1] for d1 > 0 (else swapped)
    lo = np.broadcast_to(prob.a_lo, d1.shape)
    hi = np.broadcast_to(prob.a_hi, d1.shape)
    with np.errstate(invalid="ignore"):
        c_from_lo = lo * inv
        c_from_hi = hi * inv
    e = -d2 * inv
    cl = np.where(pos, c_from_lo, np.where(neg, c_from_hi, -np.inf))
    cu = np.where(pos, c_from_hi, np.where(neg, c_from_lo, np.inf))
    el = np.where(pos | neg, e, 0.0)
    eu = np.where(pos | neg, e, 0.0)
    cl = np.where(np.isfinite(cl), cl, -np.inf)
    cu = np.where(np.isfinite(cu), cu, np.inf)
    el = np.where(np.isfinite(cl), el, 0.0)
    eu = np.where(np.isfinite(cu), eu, 0.0)
    return cl, el, cu, eu


def _alpha_static(prob: MttpProblem, cl, el, cu, eu) -> np.ndarray:
    """α_max tightened by the constraints that do not involve the next point."""
    return np.maximum(np.minimum(prob.alpha_max, _static_caps(prob, cl, el, cu, eu)), 0.0)


def _static_caps(prob: MttpProblem, cl, el, cu, eu) -> np.ndarray:
    """The caps on α of the constraints that do not involve the next point (not α_max)."""
    # axes with C'_k = 0: lo ≤ d2 α ≤ hi
    zero = np.abs(prob.d1) <= 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        cap_hi = np.where(zero & (prob.d2 > 0), prob.a_hi / prob.d2, np.inf)
        cap_lo = np.where(zero & (prob.d2 < 0), prob.a_lo / prob.d2, np.inf)
    xs = np.min(np.minimum(cap_hi, cap_lo), axis=1)
    # β_lower(α) ≤ β_upper(α) for every pair (k lower, m upper): (el_k − eu_m) α ≤ cu_m − cl_k
    for k in range(cl.shape[1]):
        for m in range(cu.shape[1]):
            g = el[:, k] - eu[:, m]
            h = cu[:, m] - cl[:, k]
            with np.errstate(divide="ignore", invalid="ignore"):
                cap = np.where((g > 1e-300) & np.isfinite(h), h / g, np.inf)
            xs = np.minimum(xs, cap)
    return xs


@dataclass(frozen=True, slots=True)
class ReachPrep:
    """What :func:`solve_reach` derives from a problem's grid and axis limits alone (not from
    α_max, α_start, α_end): kept by a caller that solves the same grid again with other caps."""

    static: np.ndarray  # (L,) caps on α of the constraints within one point
    a_b: np.ndarray  # backward maps k_i ≤ a_b·k_{i+1} + b_b
    b_b: np.ndarray
    gf: np.ndarray  # forward maps x_{i+1} ≤ gf·x_i + hf
    hf: np.ndarray
    back: tuple[np.ndarray, np.ndarray]  # the unit-slope runs of the backward and forward maps
    fwd: tuple[np.ndarray, np.ndarray]  # (rows lo, hi, unit: :func:`_runs_of`; their c)


def prepare_reach(prob: MttpProblem) -> ReachPrep:
    """The α-independent part of :func:`solve_reach` for ``prob``'s grid and axis limits
    (compiled with numba when it is installed: the same float operations as
    :func:`prepare_reach_reference`, so the same result)."""
    if prob.size < 2:
        raise PlanningError("MTTP grid needs at least 2 points")
    if not jit.HAVE_NUMBA:
        return prepare_reach_reference(prob)
    f64 = np.float64
    static, a_b, b_b, gf, hf = _PREPARE(
        np.ascontiguousarray(prob.p, dtype=f64),
        np.ascontiguousarray(prob.d1, dtype=f64),
        np.ascontiguousarray(prob.d2, dtype=f64),
        np.ascontiguousarray(np.broadcast_to(prob.a_lo, (3,)), dtype=f64),
        np.ascontiguousarray(np.broadcast_to(prob.a_hi, (3,)), dtype=f64),
    )
    return ReachPrep(static, a_b, b_b, gf, hf, _unit_runs(a_b, b_b), _unit_runs(gf, hf))


def _prepare_kernel(p, d1, d2, a_lo, a_hi):  # numba kernel of prepare_reach
    n = p.shape[0]
    static = np.empty(n)
    cl = np.empty((n, 3))
    el = np.empty((n, 3))
    cu = np.empty((n, 3))
    eu = np.empty((n, 3))
    inf = np.inf
    for i in range(n):
        xs = inf
        for k in range(3):
            x1, x2 = d1[i, k], d2[i, k]
            # _control_bounds
            inv = 1.0 / x1 if abs(x1) > 1e-12 else 0.0
            c_lo = a_lo[k] * inv
            c_hi = a_hi[k] * inv
            e = -x2 * inv
            if inv > 0:
                lo_, hi_, ee = c_lo, c_hi, e
            elif inv < 0:
                lo_, hi_, ee = c_hi, c_lo, e
            else:
                lo_, hi_, ee = -inf, inf, 0.0
            if np.isfinite(lo_):
                cl[i, k], el[i, k] = lo_, ee
            else:
                cl[i, k], el[i, k] = -inf, 0.0
            if np.isfinite(hi_):
                cu[i, k], eu[i, k] = hi_, ee
            else:
                cu[i, k], eu[i, k] = inf, 0.0
            # _static_caps: axes with C'_k = 0
            if abs(x1) <= 1e-12:
                cap_hi = a_hi[k] / x2 if x2 > 0 else inf
                cap_lo = a_lo[k] / x2 if x2 < 0 else inf
                c = cap_hi if cap_hi < cap_lo else cap_lo
                if c < xs:
                    xs = c
        for k in range(3):
            for m in range(3):
                g = el[i, k] - eu[i, m]
                h = cu[i, m] - cl[i, k]
                if g > 1e-300 and np.isfinite(h):
                    c = h / g
                    if c < xs:
                        xs = c
        static[i] = xs
    a_b = np.empty((n - 1, 3))
    b_b = np.empty((n - 1, 3))
    gf = np.empty((n - 1, 3))
    hf = np.empty((n - 1, 3))
    for i in range(n - 1):
        t = 2.0 * (p[i + 1] - p[i])
        for k in range(3):
            gb = 1.0 + t * el[i, k]
            hb = t * cl[i, k]
            if np.isfinite(hb) and gb > 1e-12:
                inv_gb = 1.0 / gb
                a_b[i, k] = inv_gb
                b_b[i, k] = -hb * inv_gb
            else:
                a_b[i, k] = 0.0
                b_b[i, k] = inf
            hh = t * cu[i, k]
            if np.isfinite(hh):
                gf[i, k] = 1.0 + t * eu[i, k]
                hf[i, k] = hh
            else:
                gf[i, k] = 0.0
                hf[i, k] = inf
    return static, a_b, b_b, gf, hf


def prepare_reach_reference(prob: MttpProblem) -> ReachPrep:
    """:func:`prepare_reach` in numpy (the reference of the compiled kernel)."""
    if prob.size < 2:
        raise PlanningError("MTTP grid needs at least 2 points")
    dp = np.diff(prob.p)
    cl, el, cu, eu = _control_bounds(prob)
    static = _static_caps(prob, cl, el, cu, eu)
    # backward: k_i = min(xs_i, min_k (k_{i+1} − 2Δ cl_k) / (1 + 2Δ el_k)) over the lower bounds
    gb = 1.0 + 2.0 * dp[:, None] * el[:-1]
    hb = 2.0 * dp[:, None] * cl[:-1]
    act_b = np.isfinite(hb) & (gb > 1e-12)
    inv_gb = np.where(act_b, 1.0 / np.where(act_b, gb, 1.0), 0.0)
    hb = np.where(act_b, hb, 0.0)
    # forward: x_{i+1} = min(k_{i+1}, min_m x_i (1 + 2Δ eu_m) + 2Δ cu_m)
    gf = 1.0 + 2.0 * dp[:, None] * eu[:-1]
    hf = 2.0 * dp[:, None] * cu[:-1]
    act_f = np.isfinite(hf)
    gf = np.where(act_f, gf, 0.0)
    hf = np.where(act_f, hf, np.inf)
    # backward candidates c_k = k_{i+1}·A_k + B_k (inactive: A = 0, B = inf)
    a_b = np.where(act_b, inv_gb, 0.0)
    b_b = np.where(act_b, -hb * inv_gb, np.inf)
    return ReachPrep(static, a_b, b_b, gf, hf, _unit_runs(a_b, b_b), _unit_runs(gf, hf))


def solve_reach(prob: MttpProblem, prep: ReachPrep | None = None) -> MttpSolution:
    """Backward (controllable) then forward (reachable) pass: the pointwise-maximal feasible α.

    ``prep``: :func:`prepare_reach` of a problem with the same grid and axis limits (default:
    derived here)."""
    t0 = time.perf_counter()
    if prob.size < 2:
        raise PlanningError("MTTP grid needs at least 2 points")
    pr = prep if prep is not None else prepare_reach(prob)
    a_b, b_b, gf, hf = pr.a_b, pr.b_b, pr.gf, pr.hf
    xs = np.maximum(np.minimum(prob.alpha_max, pr.static), 0.0)
    kb = _backward(xs, a_b, b_b, min(prob.alpha_end, float(xs[-1])), pr.back)
    if prob.alpha_start > kb[0] * (1 + 1e-9) + 1e-12:
        raise InfeasibleError(
            f"MTTP start state α={prob.alpha_start:.6g} is not controllable (max {kb[0]:.6g})"
        )
    x = _forward(kb, gf, hf, min(prob.alpha_start, float(kb[0])), pr.fwd)
    alpha = x
    dt = time.perf_counter() - t0
    return MttpSolution(prob.p, alpha, traversal_time(prob.p, alpha), dt, "reach")


def _runs_of(flag: np.ndarray) -> np.ndarray:
    """Maximal runs [lo, hi] of equal ``flag`` values: rows (lo, hi, flag) of an (R, 3) array."""
    if len(flag) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    edges = np.flatnonzero(np.diff(flag.astype(np.int8))) + 1
    lo = np.concatenate(([0], edges))
    hi = np.concatenate((edges - 1, [len(flag) - 1]))
    return np.column_stack((lo, hi, flag[lo])).astype(np.int64)


def _unit_runs(g: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runs of steps whose active maps g·x + h (inactive: h = inf) all have slope 1, and
    each step's smallest h (the min-plus recursion of those runs); compiled with numba when it
    is installed (:func:`_unit_runs_reference`: the same result)."""
    if jit.HAVE_NUMBA:
        return _UNIT_RUNS(np.ascontiguousarray(g), np.ascontiguousarray(h))
    return _unit_runs_reference(g, h)


def _unit_runs_kernel(g, h):  # numba kernel of _unit_runs
    n, w = h.shape
    c = np.empty(n)
    flag = np.empty(n, dtype=np.int64)
    runs = np.empty((n, 3), dtype=np.int64)
    r = 0
    for i in range(n):
        unit = True
        any_active = False
        ci = np.inf
        for k in range(w):
            if np.isfinite(h[i, k]):
                any_active = True
                if g[i, k] != 1.0:
                    unit = False
                if h[i, k] < ci:
                    ci = h[i, k]
        c[i] = ci
        flag[i] = 1 if (unit and any_active and np.isfinite(ci) and ci >= 0.0) else 0
        if i == 0 or flag[i] != flag[i - 1]:
            runs[r, 0], runs[r, 2] = i, flag[i]
            if r > 0:
                runs[r - 1, 1] = i - 1
            r += 1
    if r > 0:
        runs[r - 1, 1] = n - 1
    return runs[:r].copy(), c


def _unit_runs_reference(g: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_unit_runs` in numpy (the reference of the compiled kernel)."""
    active = np.isfinite(h)
    unit = np.all(~active | (g == 1.0), axis=1) & np.any(active, axis=1)
    c = np.min(np.where(active, h, np.inf), axis=1)
    unit &= np.isfinite(c) & (c >= 0.0)
    return _runs_of(unit), c


def _backward(
    xs: np.ndarray,
    a_b: np.ndarray,
    b_b: np.ndarray,
    k_end: float,
    runs: tuple[list, np.ndarray] | None = None,
) -> np.ndarray:
    """k_i = max(0, min(xs_i, min_k a_ik·k_{i+1} + b_ik)), from the end.

    Steps whose active maps all have slope 1 (straight lines: no curvature term) are a min-plus
    recursion k_i = min(xs_i, k_{i+1} + c_i), solved for a whole run with a cumulative minimum;
    the other steps run point by point.
    """
    n = len(xs)
    unit_runs, c = runs if runs is not None else _unit_runs(a_b, b_b)
    kb = np.empty(n)
    kb[-1] = k_end
    nxt = k_end
    if jit.HAVE_NUMBA:
        _BACKWARD_PASS(xs, a_b, b_b, float(k_end), unit_runs, c, kb)
        return kb
    for lo, hi, is_unit in reversed(unit_runs.tolist()):
        if is_unit:
            q = np.concatenate(([0.0], np.cumsum(c[lo : hi + 1])))  # Q_lo..Q_hi+1
            terms = xs[lo : hi + 1] + q[:-1]
            suffix = np.minimum.accumulate(terms[::-1])[::-1]
            k = np.minimum(suffix, nxt + q[-1]) - q[:-1]
            # at most xs: the prefix sums' rounding is relative to Q, not to a small cap
            kb[lo : hi + 1] = np.maximum(np.minimum(k, xs[lo : hi + 1]), 0.0)
            nxt = float(kb[lo])
            continue
        rows = zip(
            xs[lo : hi + 1].tolist(),
            a_b[lo : hi + 1, 0].tolist(), b_b[lo : hi + 1, 0].tolist(),
            a_b[lo : hi + 1, 1].tolist(), b_b[lo : hi + 1, 1].tolist(),
            a_b[lo : hi + 1, 2].tolist(), b_b[lo : hi + 1, 2].tolist(),
        )  # fmt: skip
        out = [0.0] * (hi - lo + 1)
        for m, (x_s, a0, b0, a1, b1, a2, b2) in zip(range(hi - lo, -1, -1), reversed(list(rows))):
            best = min(x_s, nxt * a0 + b0, nxt * a1 + b1, nxt * a2 + b2)
            nxt = best if best > 0.0 else 0.0
            out[m] = nxt
        kb[lo : hi + 1] = out
    return kb


def _backward_pass(xs, a_b, b_b, k_end, runs, c, kb):  # numba kernel of _backward
    n = xs.shape[0]
    kb[n - 1] = k_end
    nxt = k_end
    for r in range(runs.shape[0] - 1, -1, -1):
        lo, hi = runs[r, 0], runs[r, 1]
        if runs[r, 2]:
            # the unit-slope run as the numpy form computes it: prefix sums Q, the suffix
            # minimum of xs + Q, then min(suffix, nxt + Q_end) − Q, at least 0
            m_len = hi - lo + 1
            q = np.empty(m_len + 1)
            q[0] = 0.0
            for m in range(m_len):
                q[m + 1] = q[m] + c[lo + m]
            top = nxt + q[m_len]
            suf = 0.0
            for m in range(m_len - 1, -1, -1):
                t = xs[lo + m] + q[m]
                if m == m_len - 1 or t < suf:
                    suf = t
                k = (suf if suf <= top else top) - q[m]
                k = k if k <= xs[lo + m] else xs[lo + m]
                kb[lo + m] = k if k >= 0.0 else 0.0
            nxt = kb[lo]
            continue
        for m in range(hi, lo - 1, -1):
            best = min(
                xs[m], nxt * a_b[m, 0] + b_b[m, 0], nxt * a_b[m, 1] + b_b[m, 1],
                nxt * a_b[m, 2] + b_b[m, 2],
            )  # fmt: skip
            nxt = best if best > 0.0 else 0.0
            kb[m] = nxt


def _forward(
    kb: np.ndarray,
    gf: np.ndarray,
    hf: np.ndarray,
    x0: float,
    runs: tuple[list, np.ndarray] | None = None,
) -> np.ndarray:
    """x_{i+1} = max(0, min(kb_{i+1}, min_k g_ik·x_i + h_ik)), from the start (unit-slope runs
    vectorized as in :func:`_backward`)."""
    n = len(kb)
    unit_runs, d = runs if runs is not None else _unit_runs(gf, hf)
    x = np.empty(n)
    x[0] = x0
    xi = x0
    if jit.HAVE_NUMBA:
        _FORWARD_PASS(kb, gf, hf, float(x0), unit_runs, d, x)
        return x
    for lo, hi, is_unit in unit_runs.tolist():
        if is_unit:
            r = np.concatenate(([0.0], np.cumsum(d[lo : hi + 1])))  # R_lo..R_hi+1
            cand = kb[lo + 1 : hi + 2] - r[1:]
            best = np.minimum(np.minimum.accumulate(cand), xi)
            # at most kb: the prefix sums' rounding is relative to R, not to a small cap
            xs = np.maximum(np.minimum(best + r[1:], kb[lo + 1 : hi + 2]), 0.0)
            x[lo + 1 : hi + 2] = xs
            xi = float(xs[-1])
            continue
        fwd = zip(
            kb[lo + 1 : hi + 2].tolist(),
            gf[lo : hi + 1, 0].tolist(), hf[lo : hi + 1, 0].tolist(),
            gf[lo : hi + 1, 1].tolist(), hf[lo : hi + 1, 1].tolist(),
            gf[lo : hi + 1, 2].tolist(), hf[lo : hi + 1, 2].tolist(),
        )  # fmt: skip
        out = []
        for k_n, g0, h0, g1, h1, g2, h2 in fwd:
            best = min(k_n, xi * g0 + h0, xi * g1 + h1, xi * g2 + h2)
            xi = best if best > 0.0 else 0.0
            out.append(xi)
        x[lo + 1 : hi + 2] = out
    return x


def _forward_pass(kb, gf, hf, x0, runs, d, x):  # numba kernel of _forward
    x[0] = x0
    xi = x0
    for r in range(runs.shape[0]):
        lo, hi = runs[r, 0], runs[r, 1]
        if runs[r, 2]:
            # the numpy form: prefix sums R, the running minimum of kb − R, capped by the
            # start, plus R, at least 0
            acc = 0.0
            rr = 0.0
            for m in range(hi - lo + 1):
                rr = rr + d[lo + m]
                cand = kb[lo + 1 + m] - rr
                if m == 0 or cand < acc:
                    acc = cand
                best = acc if acc <= xi else xi
                v = best + rr
                v = v if v <= kb[lo + 1 + m] else kb[lo + 1 + m]
                x[lo + 1 + m] = v if v >= 0.0 else 0.0
            xi = x[hi + 1]
            continue
        for i in range(lo, hi + 1):
            best = min(
                kb[i + 1], xi * gf[i, 0] + hf[i, 0], xi * gf[i, 1] + hf[i, 1],
                xi * gf[i, 2] + hf[i, 2],
            )  # fmt: skip
            xi = best if best > 0.0 else 0.0
            x[i + 1] = xi


_BACKWARD_PASS = jit.lazy_njit(_backward_pass)
_FORWARD_PASS = jit.lazy_njit(_forward_pass)
_PREPARE = jit.lazy_njit(_prepare_kernel)
_UNIT_RUNS = jit.lazy_njit(_unit_runs_kernel)


def _axis_rows(prob: MttpProblem, a_alpha: sp.spmatrix, a_beta: sp.spmatrix, rows: np.ndarray):
    """Stack lo ≤ diag(d2_k)·Aα + diag(d1_k)·Aβ ≤ hi for every bounded axis as A_ub x ≤ b_ub."""
    blocks, rhs = [], []
    for k in range(3):
        lo, hi = float(prob.a_lo[k]), float(prob.a_hi[k])
        if not (np.isfinite(lo) or np.isfinite(hi)):
            continue
        m = sp.diags(prob.d2[rows, k]) @ a_alpha + sp.diags(prob.d1[rows, k]) @ a_beta
        if np.isfinite(hi):
            blocks.append(m)
            rhs.append(np.full(m.shape[0], hi))
        if np.isfinite(lo):
            blocks.append(-m)
            rhs.append(np.full(m.shape[0], -lo))
    return blocks, rhs


def solve_lp(
    prob: MttpProblem, transcription: str = "rbf", width: float = 1.0, objective: str = "uniform"
) -> MttpSolution:
    """Maximize Σ ‖C'‖⁴ α Δp (Eq. 17/22) subject to Eq. 14 with HiGHS on sparse matrices.

    ``transcription="rbf"``: α = Σ N_i(p) ξ_i, β = ½ Σ N_i'(p) ξ_i with Gaussian N_i centred on the
    grid points, width ``width`` × the local spacing (Eq. 19–25); α is then read at the grid points.
    ``transcription="fd"``: variables α_i, β_i = (α_{i+1} − α_i)/(2Δ_i), the reachability
    solver's discretization (the two solvers must then agree to solver precision).

    ``objective``: "paper" weights α by ‖C'‖⁴Δp (Eq. 17/22), "uniform" by Δp. Theorem 1 makes
    every positive weighting equivalent for the continuous problem, but the RBF problem has no
    pointwise-maximal solution: where ‖C'‖ is small (near heavy-weighted control points, e.g.
    the star's tips) the Eq. 17 weight nearly vanishes and the LP leaves dips in α there (4–6 %
    slower on the star). The uniform weight (default) stays within 0.2 % of the exact optimum.
    """
    t0 = time.perf_counter()
    n = prob.size
    p = prob.p
    dp = np.diff(p)
    w = np.zeros(n)
    w[:-1] += 0.5 * dp
    w[1:] += 0.5 * dp
    if objective == "paper":
        speed4 = np.sum(prob.d1**2, axis=1) ** 2  # Eq. 17: ‖C'‖⁴ α = ‖C'‖² v²
    elif objective == "uniform":
        speed4 = np.ones(n)
    else:
        raise PlanningError(f"unknown MTTP objective {objective!r} (known: paper, uniform)")
    cost = -(speed4 * w)
    cost = cost / max(float(np.max(np.abs(cost))), 1e-300)  # scale only (same optimum)
    if transcription == "fd":
        a_alpha = sp.identity(n, format="csr")[:-1]
        inv2 = 0.5 / dp
        a_beta = sp.diags([-inv2, inv2], [0, 1], shape=(n - 1, n), format="csr")
        blocks, rhs = _axis_rows(prob, a_alpha, a_beta, np.arange(n - 1))
        cl, el, cu, eu = _control_bounds(prob)
        ub = _alpha_static(prob, cl, el, cu, eu)
        ub = np.where(ub < BIG, ub, np.inf)
        bounds = np.column_stack([np.zeros(n), ub])
        bounds[0] = (prob.alpha_start, prob.alpha_start)
        bounds[-1] = (prob.alpha_end, prob.alpha_end)
        a_ub = sp.vstack(blocks, format="csr") if blocks else None
        b_ub = np.concatenate(rhs) if rhs else None
        res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if res.status != 0:
            raise InfeasibleError(f"MTTP LP (fd) failed: {res.message}")
        alpha = np.clip(res.x, 0.0, None)
    elif transcription == "rbf":
        h = np.empty(n)
        h[1:-1] = 0.5 * (p[2:] - p[:-2])
        h[0], h[-1] = dp[0], dp[-1]
        sig = width * h
        band = 8
        rows, cols, nv, dv = [], [], [], []
        for off in range(-band, band + 1):
            j = np.arange(max(0, -off), min(n, n - off))
            i = j + off  # basis index
            z = (p[j] - p[i]) / sig[i]
            g = np.exp(-0.5 * z * z)
            rows.append(j)
            cols.append(i)
            nv.append(g)
            dv.append(-z / sig[i] * g)
        r, c = np.concatenate(rows), np.concatenate(cols)
        nmat = sp.csr_matrix((np.concatenate(nv), (r, c)), shape=(n, n))
        dmat = sp.csr_matrix((0.5 * np.concatenate(dv), (r, c)), shape=(n, n))
        blocks, rhs = _axis_rows(prob, nmat, dmat, np.arange(n))
        inner = np.arange(1, n - 1)
        inner = inner[prob.alpha_max[inner] < BIG]
        blocks.append(nmat[inner])
        rhs.append(prob.alpha_max[inner])
        blocks.append(-nmat)
        rhs.append(np.zeros(n))
        a_ub = sp.vstack(blocks, format="csr")
        b_ub = np.concatenate(rhs)
        a_eq = nmat[[0, n - 1]]
        b_eq = np.array([prob.alpha_start, prob.alpha_end])
        res = linprog(
            cost @ nmat,
            A_ub=a_ub,
            b_ub=b_ub,
            A_eq=a_eq,
            b_eq=b_eq,
            bounds=(None, None),
            method="highs",
        )
        if res.status != 0:
            raise InfeasibleError(f"MTTP LP (rbf) failed: {res.message}")
        alpha = np.clip(nmat @ res.x, 0.0, prob.alpha_max)
        alpha[0], alpha[-1] = prob.alpha_start, prob.alpha_end
    else:
        raise PlanningError(f"unknown MTTP transcription {transcription!r} (known: rbf, fd)")
    dt = time.perf_counter() - t0
    return MttpSolution(p, alpha, traversal_time(p, alpha), dt, f"lp-{transcription}")
