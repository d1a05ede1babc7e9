"""Parameter mappers: local arc length s on a curve → curve parameter u (docs/contracts.md).

Entry-point group ``cnc_emu.mappers``:

- ``exact`` (default): on a NURBS or a trimmed piece of one (with numba), every run of a window's
  ticks on such curves in one compiled pass (``ExactMapper.map_nurbs``): tick by tick from the one
  before, a second-order predictor, then Newton on S(u) = s with the residual by adaptive
  Gauss–Legendre (6 points, halved until the halves agree to 1e-11), each step's integral by the
  6-point rule (3 points on a step under 1 % of the predictor's), knot spans crossed at their
  exact arc length, until |S(u) − s| is at round-off; no per-curve table. On other curves (and
  without numba): a piecewise cubic Hermite predictor of u(S) on a table of exact arc lengths,
  then Newton with a 6-point Gauss–Legendre integral from the nearest table node.
- ``fcp``: the paper's feed-correction polynomials (§4.3, Eq. 28–39).
- ``taylor1`` / ``taylor2``: first / second order Taylor updates of u in time (sequential), their
  drift blended out over the last fifth of each curve so that a run ends at the curve's end.

Lines and arcs (but spiral arcs) are parametrized by arc length: every mapper returns u = s there.
A mapper is called once per run of consecutive ticks on one curve (a whole window at once).
"""

from __future__ import annotations

import math
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from cnc_emu.geometry import curves as _curves
from cnc_emu.geometry import deboor
from cnc_emu.geometry.curves import Arc, Curve, Line, Nurbs
from cnc_emu.geometry.deboor import (
    nurbs_arc_lengths,
    nurbs_arc_map_batch,
    nurbs_arc_newton,
    power_spans,
)
from cnc_emu.geometry.smoothing import SubCurve
from cnc_emu.registry import MAPPER_GROUP, resolve

_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)
# the compiled NURBS map's rule for Newton steps at most _SMALL_STEP of the predictor's interval
# (and its first, stricter estimate of that interval): its error on such a step is about
# (_SMALL_STEP)^6 times the 6-point rule's on the interval, far below round-off
_GL3_X, _GL3_W = np.polynomial.legendre.leggauss(3)
_SMALL_STEP = 1e-2


@dataclass(frozen=True, slots=True)
class PrevTick:
    """The previous tick on the same curve (for sequential mappers)."""

    u: float  # curve parameter
    v: float  # [mm/s] commanded feed at that tick
    a: float  # [mm/s²] commanded tangential acceleration at that tick
    s: float = float("nan")  # [mm] local arc length at that tick (nan: unknown, from v and a)
    r: float = 0.0  # [mm] S(u) − s left by the exact mapper's NURBS map (carried on by it)


def is_arc_length_parametrized(curve: Curve) -> bool:
    """True for curves whose parameter is their arc length (lines, arcs)."""
    return isinstance(curve, Line) or (isinstance(curve, Arc) and not curve.spiral)


def gl_length(curve: Curve, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """6-point Gauss–Legendre arc length on each short interval [a_i, b_i] (signed)."""
    half = (b - a) / 2.0
    mid = (a + b) / 2.0
    x = mid[:, None] + half[:, None] * _GL_X[None, :]
    sp = curve.speed(x.ravel()).reshape(x.shape)
    return half * (sp @ _GL_W)


def _gap_lengths(curve: Curve, a: np.ndarray, b: np.ndarray, spans: Any) -> np.ndarray:
    """Arc length on each [a_i, b_i] by the curve's adaptive quadrature (compiled on a NURBS,
    ``spans`` its :func:`~cnc_emu.geometry.deboor.power_spans`: the same rule, tolerance and
    depth; no knot lies strictly inside a table gap)."""
    if spans is not None:
        out = nurbs_arc_lengths(
            spans,
            a,
            b,
            _curves._REL_TOL,
            _curves._MAX_DEPTH,
            _curves._GL_X,
            _curves._GL_W,
        )
        if out is not None:
            return out
    return curve.arc_length_between(a, b)


def _speed_and_dot(curve: Curve, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """‖C′(u)‖ and C′·C″ at u."""
    _, d1, d2 = curve.derivatives(u, 2)
    return np.linalg.norm(d1, axis=1), np.einsum("ij,ij->i", d1, d2)


def _safe_slope(u: np.ndarray, S: np.ndarray, sp: np.ndarray) -> np.ndarray:
    """du/dS = 1/‖C′‖ at the nodes; the secant slope where the curve stops (a cusp, ‖C′‖ ≈ 0)."""
    with np.errstate(divide="ignore"):
        du = 1.0 / sp
    sec = np.gradient(u, S) if len(u) > 1 else du
    bad = ~np.isfinite(du) | (du > 10.0 * np.abs(sec))
    return np.where(bad, sec, du)


class Mapper(ABC):
    """Maps local arc lengths on one curve to curve parameters.

    Subclasses implement ``_map`` for curves that are not arc-length parametrized; per-curve
    preparation (tables, polynomials) is cached for the life of the curve.
    """

    name = ""
    description = ""
    sequential = False  # True: u depends on the previous tick, not on s alone

    def __init__(self, **options: Any) -> None:
        self.options = options
        self._cache: weakref.WeakKeyDictionary[Curve, Any] = weakref.WeakKeyDictionary()

    def prepared(self, curve: Curve) -> Any:
        """Per-curve data, built once (see ``_prepare``)."""
        data = self._cache.get(curve)
        if data is None:
            data = self._prepare(curve)
            self._cache[curve] = data
        return data

    def _prepare(self, curve: Curve) -> Any:
        return None

    def map(
        self,
        curve: Curve,
        s_local: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        period: float,
        prev: PrevTick | None = None,
    ) -> np.ndarray:
        """Curve parameters for the local arc lengths ``s_local`` (consecutive ticks).

        ``v`` and ``a`` are the commanded feed and tangential acceleration at each tick, ``period``
        the tick period T; ``prev`` the previous tick on this curve, if any.
        """
        s = np.clip(np.asarray(s_local, dtype=float), 0.0, curve.length)
        if is_arc_length_parametrized(curve):
            return s
        u0, u1 = curve.interval
        u = np.clip(self._map(curve, s, np.asarray(v), np.asarray(a), period, prev), u0, u1)
        # the motion never runs backwards (an approximate mapper may wiggle where u(S) is stiff)
        if prev is not None:
            return np.maximum.accumulate(np.concatenate(([prev.u], u)))[1:]
        return np.maximum.accumulate(u)

    @abstractmethod
    def _map(
        self,
        curve: Curve,
        s: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        period: float,
        prev: PrevTick | None,
    ) -> np.ndarray: ...


# -- exact ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Table:
    u: np.ndarray  # node parameters
    S: np.ndarray  # exact arc length at the nodes
    du: np.ndarray  # du/dS at the nodes
    q: float  # bound on |C'·C''| / (2‖C'‖³) (Newton's quadratic-convergence constant)
    spans: Any = None  # a NURBS' per-span polynomials (deboor.power_spans) for the kernels


def _nurbs_piece(curve: Curve) -> tuple[Nurbs, float, float] | None:
    """(the NURBS, u0, u1) of a NURBS or of a piece of one (``geometry.smoothing``'s
    SubCurve: the base's own parameter on its interval)."""
    if isinstance(curve, Nurbs):
        return curve, 0.0, 1.0
    if isinstance(curve, SubCurve) and isinstance(curve.base, Nurbs):
        u0, u1 = curve.interval
        return curve.base, float(u0), float(u1)
    return None


class ExactMapper(Mapper):
    """Newton on the arc-length equation, |S(u) − s| at round-off: from the tick before on a
    NURBS (:meth:`map_nurbs`, compiled, many curves at once), from a Hermite predictor of u(S) on
    a per-curve table elsewhere."""

    name = "exact"
    description = "predictor + Newton correction on the arc-length equation (machine precision)"

    def __init__(
        self,
        node_spacing: float = 0.05,
        max_nodes_per_span: int = 256,
        max_newton: int = 8,
        **options: Any,
    ) -> None:
        super().__init__(**options)
        self._spans: weakref.WeakKeyDictionary[Curve, Any] = weakref.WeakKeyDictionary()
        self.node_spacing = float(node_spacing)  # [mm] target table spacing
        self.max_nodes_per_span = int(max_nodes_per_span)
        self.max_newton = int(max_newton)

    def map(
        self,
        curve: Curve,
        s_local: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        period: float,
        prev: PrevTick | None = None,
    ) -> np.ndarray:
        """As :meth:`Mapper.map`; a NURBS by :meth:`map_nurbs` (a batch of one), as the
        interpolator maps it."""
        if deboor.HAVE_NUMBA and _nurbs_piece(curve) is not None:
            s = np.asarray(s_local, dtype=float)
            out = self.map_nurbs([curve], [s], [prev])
            if out is not None:
                return out[0][0]
        return super().map(curve, s_local, v, a, period, prev)

    @staticmethod
    def batchable(curve: Curve) -> bool:
        """A NURBS or a piece of one (the smoothing's trimmed curves): :meth:`map_nurbs`."""
        return _nurbs_piece(curve) is not None

    def map_nurbs(
        self, curves: list[Curve], s_runs: list[np.ndarray], prevs: list[PrevTick | None]
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]] | None:
        """(u, points, residuals) of the ticks of many NURBS at once (consecutive runs of a
        window): the arc-length inverse in one compiled pass (:func:`~cnc_emu.geometry.deboor.
        nurbs_arc_map_batch`: tick by tick from the one before, the residual of the curves' own
        adaptive arc length at round-off), with no per-curve table. A run continues from its
        ``prevs`` tick (u, s and the residual ``r`` it left: the same tick chain as one run).
        None without numba (the caller then maps curve by curve)."""
        if not deboor.HAVE_NUMBA or not curves:
            return None
        spans = []
        ref_u = np.zeros(len(curves))
        u_end = np.ones(len(curves))
        for g, c in enumerate(curves):
            piece = _nurbs_piece(c)
            if piece is None:
                return None
            base, ref_u[g], u_end[g] = piece
            sp = self._spans.get(base)
            if sp is None:
                sp = power_spans(base.knots, base._hom, base.degree)
                self._spans[base] = sp
            spans.append(sp)
        counts = np.array([len(r) for r in s_runs], dtype=np.int64)
        ref_s = np.zeros(len(curves))
        ref_r = np.zeros(len(curves))
        for g, pv in enumerate(prevs):
            if pv is not None and np.isfinite(pv.s):
                ref_u[g], ref_s[g], ref_r[g] = pv.u, pv.s, pv.r
        lengths = np.array([c.length for c in curves])
        s = np.concatenate(s_runs)
        s = np.clip(s, 0.0, np.repeat(lengths, counts))
        out = nurbs_arc_map_batch(
            spans,
            u_end,
            counts,
            ref_u,
            ref_s,
            s,
            _curves._REL_TOL,
            _curves._MAX_DEPTH,
            self.max_newton,
            _GL_X,  # the 6-point rule, halved until the halves agree to _REL_TOL
            _GL_W,
            _GL_X,
            _GL_W,
            _GL3_X,
            _GL3_W,
            _SMALL_STEP,
            ref_r,
        )
        if out is None:  # pragma: no cover - numba checked above
            return None
        u, xyz, r = out
        hi = np.cumsum(counts).tolist()
        lo = [0, *hi[:-1]]  # (slices: np.split swaps axes per piece)
        return (
            [u[a:b] for a, b in zip(lo, hi, strict=True)],
            [xyz[a:b] for a, b in zip(lo, hi, strict=True)],
            [r[a:b] for a, b in zip(lo, hi, strict=True)],
        )

    def _prepare(self, curve: Curve) -> _Table:
        spans = (
            power_spans(curve.knots, curve._hom, curve.degree)
            if isinstance(curve, Nurbs) and deboor.HAVE_NUMBA
            else None
        )
        u0, u1 = curve.interval
        edges = np.unique(np.concatenate(([u0], curve.breakpoints(), [u1])))
        span_len = curve.arc_length_between(edges[:-1], edges[1:])
        counts = np.clip(np.ceil(span_len / self.node_spacing), 8, self.max_nodes_per_span)
        parts = [
            np.linspace(edges[i], edges[i + 1], int(counts[i]), endpoint=False)
            for i in range(len(edges) - 1)
        ]
        u = np.concatenate(parts + [np.array([u1])])
        # the table's arc lengths by the curve's adaptive quadrature (a fixed rule per gap is not
        # exact to round-off where the speed varies fast, e.g. on a tight corner blend)
        S = np.concatenate(([0.0], np.cumsum(_gap_lengths(curve, u[:-1], u[1:], spans))))
        sp, dot = _speed_and_dot(curve, u)
        du = _safe_slope(u, S, sp)
        with np.errstate(divide="ignore", invalid="ignore"):
            qq = np.abs(dot) / (2 * sp**3)
        qq = qq[np.isfinite(qq)]
        q = 2.0 * float(np.max(qq)) if len(qq) else 1.0
        return _Table(u, S, du, float(np.clip(q, 1e-12, 1e15)), spans)

    def _map(self, curve, s, v, a, period, prev):
        tab: _Table = self.prepared(curve)
        i = np.clip(np.searchsorted(tab.S, s, side="right") - 1, 0, len(tab.u) - 2)
        h = tab.S[i + 1] - tab.S[i]
        ok = h > 0
        hs = np.where(ok, h, 1.0)
        t = np.where(ok, (s - tab.S[i]) / hs, 0.0)
        t2, t3 = t * t, t * t * t
        u = (
            (2 * t3 - 3 * t2 + 1) * tab.u[i]
            + (t3 - 2 * t2 + t) * hs * tab.du[i]
            + (-2 * t3 + 3 * t2) * tab.u[i + 1]
            + (t3 - t2) * hs * tab.du[i + 1]
        )
        lo, hi = tab.u[i], tab.u[i + 1]
        u = np.clip(u, lo, hi)
        # Newton on F(u) = S(u) - s. After a step from residual f the residual is about
        # q·f² with q = |C'·C''| / (2‖C'‖³): stop once that is below round-off.
        floor = 1e-15 * max(1.0, float(tab.S[-1]))
        if tab.spans is not None:  # the same Newton, every tick in one compiled pass
            done = nurbs_arc_newton(
                tab.spans,
                tab.S[i],
                lo,
                hi,
                s,
                u,
                tab.q,
                floor,
                self.max_newton,
                _GL_X,
                _GL_W,
            )
            if done is not None:
                return done
        todo = np.arange(len(s))
        for _ in range(self.max_newton):
            uu, ll = u[todo], lo[todo]
            f = tab.S[i[todo]] + gl_length(curve, ll, uu) - s[todo]
            u[todo] = np.clip(uu - f / curve.speed(uu), ll, hi[todo])
            todo = todo[tab.q * f * f > floor]
            if len(todo) == 0:
                break
        return u


# -- feed-correction polynomials (paper §4.3) ------------------------------------------------------
@dataclass(frozen=True, slots=True)
class FcpPiece:
    S0: float  # [mm] arc length at the piece start
    S1: float  # [mm] arc length at the piece end
    tau: np.ndarray  # (8,) coefficients τ0..τ7 of f(λ) = τ0 λ^7 + … + τ7 (Eq. 30)
    test_error: float  # mean |m̃ − f(λ̃)| over the piece's midpoint test pairs (Eq. 39)


@dataclass(frozen=True, slots=True)
class FcpTable:
    pieces: tuple[FcpPiece, ...]
    starts: np.ndarray  # S0 of every piece
    coef: np.ndarray  # (n, 8)
    nodes: int  # number of (m_i, S_i) pairs from the adaptive quadrature


def _simpson(curve: Curve, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = (a + b) / 2.0
    f = curve.speed(np.concatenate([a, m, b])).reshape(3, -1)
    return (b - a) / 6.0 * (f[0] + 4.0 * f[1] + f[2])


def adaptive_pairs(
    curve: Curve, tol: float = 1e-9, min_per_span: int = 32, max_depth: int = 30
) -> tuple[np.ndarray, np.ndarray]:
    """(m_i, S_i) pairs from adaptive Simpson quadrature of ‖C′‖ (paper's [28]).

    An interval is split in halves until Simpson on it and on its halves agree to ``tol`` times
    the curve length (scaled by the interval's share of the parameter range). The pairs are the leaf
    interval ends; S_i is then the exact (adaptive Gauss–Legendre) arc length from the start.
    """
    u0, u1 = curve.interval
    edges = np.unique(np.concatenate(([u0], curve.breakpoints(), [u1])))
    lo = np.concatenate(
        [np.linspace(edges[i], edges[i + 1], min_per_span + 1)[:-1] for i in range(len(edges) - 1)]
    )
    hi = np.concatenate([lo[1:], [u1]])
    whole = _simpson(curve, lo, hi)
    budget = tol * max(float(np.sum(whole)), 1e-300) / (u1 - u0)
    ends = [np.array([u1])]
    for depth in range(max_depth):
        mid = (lo + hi) / 2.0
        left, right = _simpson(curve, lo, mid), _simpson(curve, mid, hi)
        ok = np.abs(left + right - whole) <= 15.0 * budget * (hi - lo)
        if depth == max_depth - 1:
            ok[:] = True
        ends += [lo[ok], mid[ok]]
        nok = ~ok
        if not np.any(nok):
            break
        lo, hi = np.concatenate([lo[nok], mid[nok]]), np.concatenate([mid[nok], hi[nok]])
        whole = np.concatenate([left[nok], right[nok]])
    m = np.unique(np.concatenate(ends))
    S = np.concatenate(([0.0], np.cumsum(curve.arc_length_between(m[:-1], m[1:]))))
    return m, S


def fit_fcp(
    m: np.ndarray,
    lam: np.ndarray,
    boundary: np.ndarray,
) -> np.ndarray:
    """Constrained least squares of Eq. 34 with the six boundary conditions of Eq. 36 (Eq. 38).

    ``boundary`` = [m^b, (S_N−S_0)·m_s^b, (S_N−S_0)²·m_ss^b, m^e, (S_N−S_0)·m_s^e,
    (S_N−S_0)²·m_ss^e]. Returns τ0..τ7 from the KKT system [[ΘᵀΘ, Γᵀ], [Γ, 0]]·[τ; Λ] = [Θᵀm; ζ].
    """
    powers = np.arange(7, -1, -1)
    theta = lam[:, None] ** powers[None, :]
    gamma = np.array(
        [
            [0, 0, 0, 0, 0, 0, 0, 1],
            [0, 0, 0, 0, 0, 0, 1, 0],
            [0, 0, 0, 0, 0, 2, 0, 0],
            [1, 1, 1, 1, 1, 1, 1, 1],
            [7, 6, 5, 4, 3, 2, 1, 0],
            [42, 30, 20, 12, 6, 2, 0, 0],
        ],
        dtype=float,
    )
    kkt = np.zeros((14, 14))
    kkt[:8, :8] = theta.T @ theta
    kkt[:8, 8:] = gamma.T
    kkt[8:, :8] = gamma
    rhs = np.concatenate([theta.T @ m, boundary])
    try:
        sol = np.linalg.solve(kkt, rhs)
    except np.linalg.LinAlgError:
        sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    return sol[:8]


def poly_eval(coef: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Horner evaluation of f(λ) = τ0 λ^7 + … + τ7; ``coef`` (8,) or (n, 8) row per λ."""
    c = np.atleast_2d(coef)
    out = np.broadcast_to(c[:, 0], lam.shape).astype(float)
    for k in range(1, 8):
        out = out * lam + c[:, k]
    return out


class FcpMapper(Mapper):
    """The paper's 7th-order feed-correction polynomials, split in halves until Eq. 39 holds.

    Boundary derivatives use dm/dS = 1/‖C′‖ and d²m/dS² = −(C′·C″)/‖C′‖⁴ (the paper's Eq. 35
    prints dS/dm; Eq. 36 needs the derivatives of m with respect to S, which these are).
    ``tolerance`` is ε of Eq. 39, in curve-parameter units.
    """

    name = "fcp"
    description = "paper's 7th-order feed-correction polynomials (§4.3, Eq. 28-39)"

    def __init__(self, tolerance: float = 1e-9, quad_tol: float = 1e-9, **options: Any) -> None:
        super().__init__(**options)
        self.tolerance = float(tolerance)
        self.quad_tol = float(quad_tol)

    def _prepare(self, curve: Curve) -> FcpTable:
        m, S = adaptive_pairs(curve, self.quad_tol)
        mt = (m[:-1] + m[1:]) / 2.0  # Eq. 28
        St = S[:-1] + curve.arc_length_between(m[:-1], mt)
        sp, dot = _speed_and_dot(curve, m)
        ms = _safe_slope(m, S, sp)
        with np.errstate(divide="ignore", invalid="ignore"):
            mss = -dot / sp**4
        mss = np.where(np.isfinite(mss) & (sp > 1e-9 * np.max(sp)), mss, 0.0)
        pieces: list[FcpPiece] = []
        stack = [(0, len(m) - 1)]
        while stack:
            lo, hi = stack.pop()
            span = S[hi] - S[lo]
            lam = (S[lo : hi + 1] - S[lo]) / span  # Eq. 29
            bc = np.array(
                [m[lo], span * ms[lo], span**2 * mss[lo], m[hi], span * ms[hi], span**2 * mss[hi]]
            )
            tau = fit_fcp(m[lo : hi + 1], lam, bc)
            lt = (St[lo:hi] - S[lo]) / span
            err = float(np.mean(np.abs(mt[lo:hi] - poly_eval(tau, lt))))  # Eq. 39
            if err > self.tolerance and hi - lo + 1 > 8:
                mid = (lo + hi) // 2
                stack += [(mid, hi), (lo, mid)]
                continue
            pieces.append(FcpPiece(float(S[lo]), float(S[hi]), tau, err))
        pieces.sort(key=lambda p: p.S0)
        return FcpTable(
            tuple(pieces),
            np.array([p.S0 for p in pieces]),
            np.array([p.tau for p in pieces]),
            len(m),
        )

    def _map(self, curve, s, v, a, period, prev):
        tab: FcpTable = self.prepared(curve)
        k = np.clip(np.searchsorted(tab.starts, s, side="right") - 1, 0, len(tab.pieces) - 1)
        s0 = tab.starts[k]
        s1 = np.array([p.S1 for p in tab.pieces])[k]
        lam = (s - s0) / (s1 - s0)
        return poly_eval(tab.coef[k], lam)


# -- Taylor ----------------------------------------------------------------------------------------
TAYLOR_END_BLEND = 0.2  # share of the curve length over which the Taylor drift is blended out


def _end_weight(s: np.ndarray, length: float, blend: float) -> np.ndarray:
    """Quintic smoothstep 0 → 1 over the last ``blend`` share of the curve (1 at its end)."""
    return 1.0 - _end_rest(s, length, blend)


def _end_rest(s: np.ndarray, length: float, blend: float) -> np.ndarray:
    """1 − the smoothstep, computed from the distance to the end without cancellation:
    (1 − x)³(1 + 3x + 6x²), exactly 0 at the end, so the drift's share near the end is exact."""
    b = blend * length
    if b <= 0.0:
        return np.where(s >= length, 0.0, 1.0)
    y = np.clip((length - s) / b, 0.0, 1.0)  # 1 − x
    x = 1.0 - y
    return y * y * y * (1.0 + x * (3.0 + 6.0 * x))


class Taylor1Mapper(Mapper):
    """First-order Taylor update u ← u + v·T/‖C′(u)‖ (drifts; for comparison).

    The drift is blended out over the last ``end_blend`` share of the curve, so that a run ends
    exactly at the curve's end (and the next curve starts where this one ends): there the Taylor
    value's offset from the exact parameter u(s) is scaled by (1 − w(s_k)) / (1 − w(s_{k−1})) at
    every tick, w a quintic smoothstep from 0 to 1. Before the blend the update is the plain
    Taylor step; at w = 1 (the end) u is exact.
    """

    name = "taylor1"
    description = "first-order Taylor parameter update (for comparison)"
    sequential = True
    order = 1

    def __init__(self, end_blend: float = TAYLOR_END_BLEND, **options: Any) -> None:
        super().__init__(**options)
        self.end_blend = float(end_blend)

    def _map(self, curve, s, v, a, period, prev):
        n = len(s)
        u = np.empty(n)
        u1 = curve.interval[1]
        length = curve.length
        if prev is None:
            cur = float(curve.u_at_length(s[:1])[0])
            s_prev = float(s[0])
        else:
            cur = min(self._step(curve, prev.u, prev.v, prev.a, period), u1)
            s_prev = prev.s
            if not np.isfinite(s_prev):
                s_prev = float(s[0]) - prev.v * period - 0.5 * prev.a * period**2
        rest = _end_rest(np.concatenate(([s_prev], s)), length, self.end_blend)  # 1 − w
        blend = np.flatnonzero(rest[1:] < 1.0)
        exact = np.zeros(n)
        if len(blend):
            exact[blend] = curve.u_at_length(s[blend])
        # g_k = (1 − w_k) / (1 − w_{k−1}): the share of the drift kept at tick k (from rest = 1 − w)
        with np.errstate(divide="ignore", invalid="ignore"):
            keep = np.where(rest[:-1] > 0.0, rest[1:] / rest[:-1], 0.0)
        for i in range(n):
            if i:
                cur = min(self._step(curve, cur, float(v[i - 1]), float(a[i - 1]), period), u1)
            if rest[i + 1] < 1.0:
                cur = float(exact[i] + keep[i] * (cur - exact[i]))
            u[i] = cur
        return u

    def _step(self, curve: Curve, u: float, v: float, a: float, period: float) -> float:
        breaks = curve.breakpoints()
        rest = period
        c1, c2 = self._coefficients(curve, u, v, a)
        while True:
            du = c1 * rest + c2 * rest**2
            k = int(np.searchsorted(breaks, u, side="right"))
            if k == len(breaks) or u + du <= breaks[k] or rest <= 0.0:
                return u + du
            # the step crosses a knot, where the curve's third derivative jumps: step to the
            # knot (the time τ this side's polynomial takes), then on from it with the other
            # side's derivatives, so that no step uses a polynomial beyond its own span
            b = float(breaks[k])
            tau = _time_to(b - u, c1, c2, rest)
            at_knot = self._coefficients(curve, b, v + a * tau, a, cusp_ok=True)
            if at_knot is None:
                return u + du  # a cusp at the knot: no derivatives to go on with there
            u, v, rest = b, v + a * tau, rest - tau
            c1, c2 = at_knot

    def _coefficients(
        self, curve: Curve, u: float, v: float, a: float, cusp_ok: bool = False
    ) -> tuple[float, float] | None:
        """(c1, c2) of the step u(t) ≈ u + c1·t + c2·t² from u at feed v, acceleration a
        (``cusp_ok``: None where the curve's parametric speed is zero there)."""
        _, d1, d2 = curve.derivatives(np.array([u]), 2)
        sp2 = float(d1[0] @ d1[0])
        if cusp_ok and not sp2 > 0.0:
            return None
        sp = sp2**0.5
        c1 = v / sp
        if self.order < 2:
            return c1, 0.0
        dot = float(d1[0] @ d2[0])
        return c1, 0.5 * (a / sp - v * v * dot / (sp2 * sp2))


def _time_to(du: float, c1: float, c2: float, period: float) -> float:
    """The t in [0, period] with c1·t + c2·t² = du (the step's own polynomial reaching a knot
    ``du`` ahead; du ≤ the whole step, so a root exists in the period)."""
    if abs(c2) * period < 1e-12 * max(abs(c1), 1e-300):
        t = du / c1 if c1 > 0 else period
    else:
        den = c1 + math.sqrt(max(c1 * c1 + 4.0 * c2 * du, 0.0))
        t = 2.0 * du / den if den > 0 else period
    return min(max(t, 0.0), period)


class Taylor2Mapper(Taylor1Mapper):
    """Second-order Taylor update u ← u + vT/‖C′‖ + T²/2·(a/‖C′‖ − v²·C′·C″/‖C′‖⁴)."""

    name = "taylor2"
    description = "second-order Taylor parameter update (for comparison)"
    order = 2


def get_mapper(name_or_mapper: str | Mapper = "exact", **options: Any) -> Mapper:
    """A mapper instance from its registered name (or the instance itself)."""
    if isinstance(name_or_mapper, Mapper):
        return name_or_mapper
    cls = resolve(MAPPER_GROUP, name_or_mapper)
    return cls(**options)
