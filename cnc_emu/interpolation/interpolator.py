"""Fixed-period interpolator: s_k = s(kT) from a FeedProfile → (segment, u_k) → C(u_k).

Whole windows at once: lines and arcs (arc-length parametrized) are evaluated for every tick with
array arithmetic over all segments; every other curve (NURBS) goes through the mapper once per
run of consecutive ticks on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from cnc_emu.config import MachineConfig
from cnc_emu.errors import InterpolationError
from cnc_emu.geometry.curves import Arc, Line
from cnc_emu.geometry.path import Path
from cnc_emu.interpolation.mappers import Mapper, PrevTick, get_mapper
from cnc_emu.planning.profile import FeedProfile

_KIND_LINE, _KIND_ARC, _KIND_OTHER = 0, 1, 2
_TICK_EPS = 1e-9  # [periods] a tick this close to a window edge belongs to the edge
_BLOCK = 16384  # ticks per vectorized block (keeps the working set in cache)


@dataclass(frozen=True, slots=True)
class Setpoints:
    """One setpoint per period (a window, or a whole run once concatenated)."""

    k: np.ndarray  # (n,) int64 period index
    t: np.ndarray  # [s] (n,) k·T
    s: np.ndarray  # [mm] (n,) commanded arc length from the program start
    feed: np.ndarray  # [mm/s] (n,) commanded feed
    accel: np.ndarray  # [mm/s²] (n,) commanded tangential acceleration
    jerk: np.ndarray  # [mm/s³] (n,) commanded tangential jerk
    segment: np.ndarray  # (n,) int path segment index
    u: np.ndarray  # (n,) curve parameter on that segment
    xyz: np.ndarray  # [mm] (n, 3) axis setpoints

    def __len__(self) -> int:
        return len(self.k)

    def __getitem__(self, index: slice) -> Setpoints:
        """The setpoints of a slice of periods, every column sliced alike."""
        if not isinstance(index, slice):
            raise TypeError(f"Setpoints are sliced, not indexed ({index!r})")
        return Setpoints(*(getattr(self, f.name)[index] for f in fields(self)))

    @staticmethod
    def empty() -> Setpoints:
        z = np.zeros(0)
        return Setpoints(
            np.zeros(0, np.int64), z, z, z, z, z, np.zeros(0, int), z, np.zeros((0, 3))
        )

    @staticmethod
    def concatenate(parts: list[Setpoints]) -> Setpoints:
        """Join windows in order."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return Setpoints.empty()
        return Setpoints(
            *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(Setpoints))
        )


def window_ticks(t_offset: float, duration: float, period: float, last: bool) -> tuple[int, int]:
    """Tick range [k_first, k_stop) of a profile covering [t_offset, t_offset + duration].

    A tick on the end boundary belongs to the next window, except for the last window, which
    also gets the first tick at or after its end (the final, at-rest setpoint).
    """
    k_first = math.ceil(t_offset / period - _TICK_EPS)
    end = (t_offset + duration) / period
    k_stop = math.ceil(end - _TICK_EPS)
    if last:
        k_stop = math.ceil(end - _TICK_EPS) + 1
    return k_first, max(k_stop, k_first)


class Interpolator:
    """Samples FeedProfiles of one Path at the machine period and maps them onto the curves."""

    def __init__(
        self,
        path: Path,
        machine: MachineConfig,
        mapper: str | Mapper = "exact",
        period: float | None = None,
    ) -> None:
        self.path = path
        self.machine = machine
        self.period = float(period if period is not None else machine.period)
        self.mapper = get_mapper(mapper)
        self._kind = np.zeros(0, dtype=np.int8)
        self._p0 = np.zeros((0, 3))
        self._e1 = np.zeros((0, 3))
        self._e2 = np.zeros((0, 3))
        self._nrm = np.zeros((0, 3))
        self._rad = np.zeros(0)
        self._w = np.zeros(0)
        self._rh = np.zeros(0)
        self._len = np.zeros(0)
        self._known = 0  # segments in the arrays (a lazy path grows as it is built)
        self._grow(len(path) if not path.is_lazy else 0)
        self._last: tuple[int, PrevTick] | None = None

    def _grow(self, n: int) -> None:
        """Per-segment arrays for segments [0, n) (lines and arcs evaluated in closed form)."""
        k0 = self._known
        if n <= k0:
            return
        cap = len(self._kind)
        if n > cap:
            new_cap = max(n, 2 * cap)

            def wider(a: np.ndarray) -> np.ndarray:
                out = np.zeros((new_cap,) + a.shape[1:], dtype=a.dtype)
                out[:cap] = a
                return out

            self._kind = wider(self._kind)
            self._kind[cap:] = _KIND_OTHER
            self._p0, self._e1, self._e2 = wider(self._p0), wider(self._e1), wider(self._e2)
            self._nrm, self._rad, self._w = wider(self._nrm), wider(self._rad), wider(self._w)
            self._rh, self._len = wider(self._rh), wider(self._len)
        segs = self.path.segments
        for i in range(k0, n):
            c = segs[i].curve
            self._len[i] = c.length
            if isinstance(c, Line):
                self._kind[i] = _KIND_LINE
                self._p0[i] = c.p0
                self._e1[i] = c.direction
            elif isinstance(c, Arc) and not c.spiral:  # a spiral goes through the mapper
                self._kind[i] = _KIND_ARC
                self._p0[i] = c.center
                self._e1[i], self._e2[i], self._nrm[i] = c.e1, c.e2, c.normal
                self._rad[i] = c.radius
                self._w[i] = c.sweep / c.length
                self._rh[i] = c.height / c.length
        self._known = n

    def reset(self) -> None:
        """Forget the previous tick (sequential mappers restart from the exact parameter)."""
        self._last = None

    def map_s(
        self, s: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(segment, u, xyz) for consecutive ticks with global arc lengths ``s``."""
        s = np.asarray(s, dtype=float)
        if not np.all(np.isfinite(s)):
            raise InterpolationError("commanded arc length is not finite")
        idx, local = self.path.locate(s)
        if len(idx):
            self._grow(int(np.max(idx)) + 1)
        local = np.minimum(local, self._len[idx])
        kind = self._kind[idx]
        u = local.copy()
        xyz = np.empty((len(s), 3))
        lin = kind == _KIND_LINE
        if np.any(lin):
            ii = idx[lin]
            xyz[lin] = self._p0[ii] + local[lin, None] * self._e1[ii]
        arc = kind == _KIND_ARC
        if np.any(arc):
            ii = idx[arc]
            th = local[arc] * self._w[ii]
            r = self._rad[ii, None]
            xyz[arc] = (
                self._p0[ii]
                + r * np.cos(th)[:, None] * self._e1[ii]
                + r * np.sin(th)[:, None] * self._e2[ii]
                + (local[arc] * self._rh[ii])[:, None] * self._nrm[ii]
            )
        other = np.flatnonzero(kind == _KIND_OTHER)
        if len(other):
            cuts = np.flatnonzero(np.diff(idx[other]) != 0) + 1
            runs = [r for r in np.split(other, cuts) if len(r)]
            batch = getattr(self.mapper, "map_nurbs", None)
            segments = self.path.segments
            curves = [segments[int(idx[r[0]])].curve for r in runs]
            nurbs = []
            if batch is not None:
                ok = self.mapper.batchable  # type: ignore[attr-defined]
                nurbs = [g for g, c in enumerate(curves) if ok(c)]
            done = set()
            resid: dict[int, float] = {}  # the residual the NURBS map left at a run's end
            if batch is not None and nurbs:
                prevs = [None] * len(nurbs)
                if self._last is not None and nurbs[0] == 0 and self._last[0] == idx[runs[0][0]]:
                    prevs[0] = self._last[1]
                out = batch([curves[g] for g in nurbs], [local[runs[g]] for g in nurbs], prevs)
                if out is not None:
                    for g, uu, pts, rr in zip(nurbs, out[0], out[1], out[2], strict=True):
                        u[runs[g]] = uu
                        xyz[runs[g]] = pts
                        resid[g] = float(rr[-1])
                    done = set(nurbs)
            for g, run in enumerate(runs):
                seg = int(idx[run[0]])
                last = run[-1]
                if g not in done:
                    curve = curves[g]
                    prev = self._last[1] if self._last and self._last[0] == seg else None
                    uu = self.mapper.map(curve, local[run], v[run], a[run], self.period, prev)
                    u[run] = uu
                    xyz[run] = curve(uu)
                self._last = (
                    seg,
                    PrevTick(
                        float(u[last]),
                        float(v[last]),
                        float(a[last]),
                        float(local[last]),
                        resid.get(g, 0.0),
                    ),
                )
        if len(s) and kind[-1] != _KIND_OTHER:
            self._last = None
        if not np.all(np.isfinite(xyz)):
            raise InterpolationError("a setpoint is not finite")
        return idx, u, xyz

    def sample(self, profile: FeedProfile, k_first: int, k_stop: int, t_offset: float = 0.0):
        """Setpoints for ticks k_first ≤ k < k_stop of ``profile`` placed at ``t_offset``."""
        if k_stop - k_first > _BLOCK:  # cache-sized blocks
            parts = [
                self.sample(profile, k0, min(k0 + _BLOCK, k_stop), t_offset)
                for k0 in range(k_first, k_stop, _BLOCK)
            ]
            return Setpoints.concatenate(parts)
        k = np.arange(k_first, k_stop, dtype=np.int64)
        t = k * self.period
        s, v, a, j = profile.at(t - t_offset)
        seg, u, xyz = self.map_s(s, v, a)
        return Setpoints(k, t, s, v, a, np.asarray(j, dtype=float), seg, u, xyz)

    def window(self, profile: FeedProfile, t_offset: float = 0.0, last: bool = True) -> Setpoints:
        """All ticks of one profile window (see :func:`window_ticks`)."""
        k0, k1 = window_ticks(t_offset, profile.duration, self.period, last)
        return self.sample(profile, k0, k1, t_offset)


def interpolate(
    path: Path, profile: FeedProfile, machine: MachineConfig, mapper: str | Mapper = "exact"
) -> Setpoints:
    """Setpoints of a whole profile (convenience for scripts and tests)."""
    return Interpolator(path, machine, mapper).window(profile, 0.0, last=True)
