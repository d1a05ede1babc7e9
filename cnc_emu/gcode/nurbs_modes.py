"""The two NURBS dialects as interpreter modes: Fanuc ``G6.2`` and LinuxCNC ``G5.2 ... G5.3``.

Fanuc: ``G6.2 [P order] K knot X Y Z [R weight] [F feed]`` opens the curve with its first knot
and first control point (which must be the current position, or is taken from it when no axis
word is given); each ``K X Y Z [R]`` block adds a knot and a control point; then ``order`` lone
``K`` blocks close it. LinuxCNC: the current position is the first control point (weight 1, or
the P of a ``G5.2 P..`` block without X/Y); each ``X Y P`` block adds one; ``G5.3`` closes it.
The order is 3 unless an L word above 3 is given, exactly as LinuxCNC's ``convert_nurbs``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from cnc_emu.gcode.nurbs import (
    NurbsSpecError,
    linuxcnc_knots,
    normalize_knots,
    polyline_length,
    sample_nurbs,
    validate_knots,
)
from cnc_emu.gcode.program import NurbsMove

if TYPE_CHECKING:
    from cnc_emu.gcode.block import BlockExecutor

AXES = ("X", "Y", "Z")


def _err(message: str, letter: str | None = None, line: int = 0):
    from cnc_emu.gcode.block import BlockError

    return BlockError(message, letter, line=line)


class _Fanuc:
    __slots__ = ("order", "line", "knots", "knot_lines", "points", "weights", "closing", "w0")

    def __init__(self, order: int, line: int) -> None:
        self.order = order
        self.line = line
        self.knots: list[float] = []
        self.knot_lines: list[int] = []
        self.points: list[list[float]] = []
        self.weights: list[float] = []
        self.closing = 0
        self.w0: dict[str, float] = {}


class NurbsModes:
    """NURBS state of one interpreter run."""

    def __init__(self, ex: BlockExecutor) -> None:
        self.ex = ex
        self.fanuc: _Fanuc | None = None
        self.g52: list[tuple[float, float, float]] | None = None  # (x, y, weight)
        self.g52_order = 3
        self.g52_line = 0
        self.cycle = (0.0, 0.0)  # [mm] G5 first-control-point offset when I, J are omitted

    @property
    def active(self) -> bool:
        """A G6.2 definition is open."""
        return self.fanuc is not None

    @property
    def idle(self) -> bool:
        """No NURBS definition of either dialect is open."""
        return self.fanuc is None and self.g52 is None

    # -- Fanuc G6.2 ----------------------------------------------------------------------------
    def fanuc_start(self, w: dict[str, float], line: int) -> None:
        ex = self.ex
        order_v = w.get("P", 4.0)
        if order_v != round(order_v) or order_v < 2:
            raise _err("G6.2 NURBS order P must be an integer of at least 2", "P")
        if "K" not in w:
            raise _err("G6.2 NURBS: K word (first knot) missing", "G")
        if not ex.inverse_time and ex.feed == 0.0:
            raise _err("Cannot make a NURBS with 0 feedrate", "G")
        if ex.inverse_time and "F" not in w:
            raise _err("F word missing with inverse time G6.2 move", "G")
        for bad in ("I", "J", "L", "Q"):
            if bad in w:
                raise _err(f"{bad} word not allowed in a G6.2 NURBS block", bad)
        st = _Fanuc(int(order_v), line)
        st.w0 = dict(w)
        first = ex.pos
        if any(a in w for a in AXES):
            p = ex._target(w, False)
            tol = 1e-4 * ex.unit
            if max(abs(p[k] - first[k]) for k in range(3)) > tol:
                raise _err(
                    "G6.2 NURBS: first control point must equal the current position "
                    f"({_fmt(ex, first)})",
                    next(a for a in AXES if a in w),
                )
        self._add_point(st, list(first), w, line)
        self.fanuc = st

    def _add_point(self, st: _Fanuc, p: list[float], w: dict[str, float], line: int) -> None:
        k = w["K"]
        if st.knots and k < st.knots[-1]:
            raise _err("G6.2 NURBS knots must be non-decreasing", "K")
        r = w.get("R", 1.0)
        if r <= 0.0:
            raise _err("G6.2 NURBS weight R must be positive", "R")
        st.knots.append(k)
        st.knot_lines.append(line)
        st.points.append(p)
        st.weights.append(r)

    def consumes(self, w: dict[str, float], groups: dict, mgroups: dict) -> bool:
        """True if the block belongs to the open G6.2 definition (raise if it breaks it)."""
        st = self.fanuc
        if st is None:
            return False
        if not w and not groups and not mgroups:
            return True
        if groups.get(1) is not None or "K" not in w or groups or mgroups:
            self._incomplete(st)
        return True

    def _incomplete(self, st: _Fanuc) -> None:
        n = len(st.points)
        raise _err(
            f"G6.2 NURBS from line {st.line} is incomplete: {len(st.knots)} knots given, "
            f"{n + st.order} needed (control points {n} + order {st.order})",
            None,
        )

    def continue_block(self, w: dict[str, float], groups: dict, line: int) -> None:
        st = self.fanuc
        assert st is not None
        if not w:
            return  # a block of comments only (a MSG, a blank N line) inside the definition
        ex = self.ex
        has_axes = any(a in w for a in AXES)
        for bad in ("I", "J", "L", "Q", "P", "S", "T"):
            if bad in w:
                raise _err(f"{bad} word not allowed in a G6.2 NURBS block", bad)
        if has_axes or "R" in w:
            if st.closing:
                raise _err("G6.2 NURBS: control point after the closing knots", "K")
            prev = st.points[-1]
            p = list(prev)
            for i, a in enumerate(AXES):
                if a in w:
                    v = w[a] * ex.unit
                    p[i] = prev[i] + v if ex.incremental else v + ex.g5x[i] + ex.g92[i] + ex.tlo[i]
            self._add_point(st, p, w, line)
            return
        k = w["K"]
        if k < st.knots[-1]:
            raise _err("G6.2 NURBS knots must be non-decreasing", "K")
        st.knots.append(k)
        st.knot_lines.append(line)
        st.closing += 1
        if st.closing == st.order:
            self._complete(st, line)

    def _complete(self, st: _Fanuc, line: int) -> None:
        try:
            validate_knots(st.knots, len(st.points), st.order)
        except NurbsSpecError as exc:
            bad_line = st.knot_lines[exc.index] if exc.index >= 0 else line
            raise _err(exc.message, "K", line=bad_line) from None
        self.fanuc = None
        self._emit(st.line, st.order - 1, normalize_knots(st.knots), st.points, st.weights, st.w0)

    # -- LinuxCNC G5.2 / G5.3 --------------------------------------------------------------------
    def linuxcnc(self, code: int, w: dict[str, float], line: int) -> None:
        ex = self.ex
        if code == 52:
            has_x, has_y = "X" in w, "Y" in w
            if has_x != has_y:
                raise _err("You must specify both X and Y coordinates for Control Points", "X")
            pending = self.g52 is not None and ex.motion == 52
            p = w.get("P", -1.0)
            if not has_x and p > 0 and pending:
                raise _err("Can specify P without X and Y only for the first control point", "P")
            if p <= 0 and pending:
                raise _err("Must specify positive weight P for every Control Point", "P")
            if not ex.inverse_time and ex.feed == 0.0:
                raise _err("Cannot make a NURBS with 0 feedrate", "G")
            if not pending:
                w0 = p if (not has_x and p > 0) else 1.0
                self.g52 = [(ex.pos[0], ex.pos[1], w0)]
                self.g52_order = 3
                self.g52_line = line
            if "L" in w and w["L"] > 3:
                if w["L"] != round(w["L"]):
                    raise _err("G5.2 NURBS order L must be an integer", "L")
                self.g52_order = int(w["L"])
            if has_x:
                end = ex._target(w, False)
                weight = p if p > 0 else 1.0
                assert self.g52 is not None
                self.g52.append((end[0], end[1], weight))
            ex.motion = 52
            return
        # G5.3
        if ex.motion != 52 or self.g52 is None:
            raise _err("Cannot use G5.3 without G5.2 first", "G")
        pts = self.g52
        order = self.g52_order
        if len(pts) < order:
            raise _err(
                "You must specify a number of control points at least equal to the order "
                f"L = {order}",
                "G",
            )
        self.g52 = None
        ex.motion = None
        z = ex.pos[2]
        points = [[x, y, z] for x, y, _ in pts]
        self._emit(
            self.g52_line,
            order - 1,
            tuple(linuxcnc_knots(len(pts), order)),
            points,
            [wt for _, _, wt in pts],
            {},
        )

    # -- LinuxCNC G5 (cubic) and G5.1 (quadratic) splines -----------------------------------------
    def spline(self, code: int, w: dict[str, float], line: int) -> None:
        """G5 X Y [I J] P Q (cubic Bezier) and G5.1 X Y I J (quadratic), LinuxCNC's rules."""
        from cnc_emu.gcode.modal import Plane

        ex = self.ex
        if ex.inverse_time:
            if "F" not in w:
                raise _err("F word missing with inverse time arc move", "G")
        elif ex.feed == 0.0:
            raise _err("Cannot make arc with zero feed rate", "G")
        if ex.plane is not Plane.XY:
            raise _err("Splines must be in the XY plane", "G")
        if "Z" in w:
            raise _err("Splines may not have motion in Z, A, B, or C", "Z")
        u = ex.unit
        x0, y0, z0 = ex.pos
        end = ex._target(w, False)
        if code == 51:
            if "I" not in w or "J" not in w:
                raise _err("Must specify both I and J with G5.1", "G")
            pts = [(x0, y0), (x0 + w["I"] * u, y0 + w["J"] * u), (end[0], end[1])]
            order = 3
        else:
            if ("I" in w) != ("J" in w):
                raise _err("Must specify both I and J, or neither", "G")
            if "I" in w:
                c1 = (x0 + w["I"] * u, y0 + w["J"] * u)
            else:
                c1 = (x0 + self.cycle[0], y0 + self.cycle[1])
            if "P" not in w or "Q" not in w:
                raise _err("Must specify both P and Q with G5", "G")
            c2 = (end[0] + w["P"] * u, end[1] + w["Q"] * u)
            pts = [(x0, y0), c1, c2, (end[0], end[1])]
            order = 4
            self.cycle = (-w["P"] * u, -w["Q"] * u)
        self._emit(
            line,
            order - 1,
            tuple(linuxcnc_knots(len(pts), order)),
            [[px, py, z0] for px, py in pts],
            [1.0] * len(pts),
            w,
        )
        ex.pos = [end[0], end[1], z0]

    def check_closed(self, line: int, code: int | None = None) -> None:
        """Called before other motion and at program end: nothing may be left open."""
        if self.fanuc is not None:
            self._incomplete(self.fanuc)
        if self.g52 is not None and self.ex.motion == 52 and code not in (52, 53):
            raise _err(f"G5.2 NURBS from line {self.g52_line} not closed with G5.3", "G")

    # -- output ---------------------------------------------------------------------------------
    def _emit(
        self,
        line: int,
        degree: int,
        knots: tuple[float, ...],
        points: list[list[float]],
        weights: list[float],
        w0: dict[str, float],
    ) -> None:
        ex = self.ex
        pts = np.asarray(points, dtype=float)
        if np.all(pts == pts[0]):
            return  # a curve that does not move
        if ex.inverse_time:
            f = w0.get("F", ex.feed)
            length = polyline_length(sample_nurbs(degree, knots, pts, np.asarray(weights), 64))
            feed = length * f / 60.0
        else:
            feed = ex.feed * ex.unit / 60.0
        ex.limits.check_nurbs(degree, knots, points, weights, line)
        start = tuple(float(v) for v in points[0])
        end = tuple(float(v) for v in points[-1])
        ex.items.append(
            NurbsMove(
                line=line,
                start=start,  # type: ignore[arg-type]
                end=end,  # type: ignore[arg-type]
                degree=degree,
                knots=knots,
                points=tuple(tuple(float(v) for v in p) for p in points),  # type: ignore[misc]
                weights=tuple(float(v) for v in weights),
                feed=feed,
                path_mode=ex.path_mode,
                blend_tolerance=ex.blend_tol,
            )
        )
        ex.pos = list(end)


def _fmt(ex: BlockExecutor, p: list[float]) -> str:
    prog = [(p[i] - ex.g5x[i] - ex.g92[i] - ex.tlo[i]) / ex.unit for i in range(3)]
    return ", ".join(f"{a}{v:.4f}" for a, v in zip(AXES, prog))
