"""Soft-limit checks of canonical segments against the machine's axis travel.

Lines are checked at their end points (convexity), arcs by their true extent, NURBS first by the
convex hull of their control points (a positive-weight NURBS lies inside it) and, if that box
leaves the travel, by dense exact sampling of the curve itself.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cnc_emu.config import MachineConfig
from cnc_emu.gcode.nurbs import sample_nurbs

LIMIT_EPS = 1e-9  # [mm]


class SoftLimits:
    """Axis travel of a machine config (no limits when the machine is None)."""

    def __init__(self, machine: MachineConfig | None) -> None:
        self.enabled = machine is not None
        if machine is None:
            self.lo = [-np.inf] * 3
            self.hi = [np.inf] * 3
            self.absent_axes: tuple[str, ...] = ()
        else:
            self.lo = machine.axis_array("min")
            self.hi = machine.axis_array("max")
            self.absent_axes = tuple(a.upper() for a in ("x", "y", "z") if a not in machine.axes)

    def _fail(self, kind: str, line: int, axis: int, value: float) -> None:
        from cnc_emu.gcode.block import BlockError

        name = "XYZ"[axis]
        if value > self.hi[axis]:
            detail = f"{name}={value:.4f} > max {self.hi[axis]:.4f}"
            side = "positive"
        else:
            detail = f"{name}={value:.4f} < min {self.lo[axis]:.4f}"
            side = "negative"
        raise BlockError(
            f"{kind} move on line {line} would exceed {name}'s {side} limit ({detail})",
            name,
            line=line,
        )

    def check_box(self, lo: Sequence[float], hi: Sequence[float], line: int, kind: str) -> None:
        """Fail if the axis-aligned box [lo, hi] leaves the travel."""
        if not self.enabled:
            return
        for k in range(3):
            if hi[k] > self.hi[k] + LIMIT_EPS:
                self._fail(kind, line, k, hi[k])
            if lo[k] < self.lo[k] - LIMIT_EPS:
                self._fail(kind, line, k, lo[k])

    def check_line(
        self, start: Sequence[float], end: Sequence[float], line: int, kind: str
    ) -> None:
        """A straight move stays inside the box iff its end does (the start was checked)."""
        if not self.enabled:
            return
        for k in range(3):
            v = end[k]
            if v > self.hi[k] + LIMIT_EPS or v < self.lo[k] - LIMIT_EPS:
                self._fail(kind, line, k, v)

    def check_nurbs(
        self,
        degree: int,
        knots: tuple[float, ...],
        points: Sequence[Sequence[float]],
        weights: Sequence[float],
        line: int,
    ) -> None:
        """Check the curve itself: hull first, then dense exact samples where needed."""
        if not self.enabled:
            return
        pts = np.asarray(points, dtype=float)
        lo_h, hi_h = pts.min(axis=0), pts.max(axis=0)
        if np.all(hi_h <= np.asarray(self.hi) + LIMIT_EPS) and np.all(
            lo_h >= np.asarray(self.lo) - LIMIT_EPS
        ):
            return
        samples = sample_nurbs(degree, knots, pts, np.asarray(weights, dtype=float), 256)
        samples = np.vstack([samples, pts[-1]])
        self.check_box(samples.min(axis=0), samples.max(axis=0), line, "NURBS")
