"""Motion and offsets of the block executor: targets, G0/G1/G2/G3 moves, G10/G28/G30/G92.

``MotionMixin`` is mixed into :class:`cnc_emu.gcode.block.BlockExecutor`; it reads and writes
the executor's modal state (``pos``, ``g5x``, ``g92``, ``unit``, ``plane``, ``feed``, ...).
Everything is in mm and machine coordinates.
"""

from __future__ import annotations

import math

from cnc_emu.gcode.arcs import ArcSpecError, arc_bounds, center_from_radius, check_center, sweep
from cnc_emu.gcode.modal import CYCLES, Plane
from cnc_emu.gcode.program import ArcMove, LineMove, PathMode, RapidMove

INCH = 25.4
AXES = ("X", "Y", "Z")
AXIS_SET = frozenset(AXES)
_NORMALS = {Plane.XY: (0.0, 0.0, 1.0), Plane.XZ: (0.0, 1.0, 0.0), Plane.YZ: (1.0, 0.0, 0.0)}
_PLANE_LETTERS = {Plane.XY: ("I", "J", "K"), Plane.XZ: ("K", "I", "J"), Plane.YZ: ("J", "K", "I")}
_PLANE_NAMES = {Plane.XY: "XY", Plane.XZ: "XZ", Plane.YZ: "YZ"}


def _slot_setters(cls: type, names: tuple[str, ...]) -> tuple:
    """Slot descriptors' setters of a frozen slots dataclass, base classes included."""
    out = []
    for name in names:
        for klass in cls.__mro__:
            d = klass.__dict__.get(name)
            if d is not None and hasattr(d, "__set__"):
                out.append(d.__set__)
                break
        else:
            raise TypeError(f"{cls.__name__}.{name} is not a slot")
    return tuple(out)


_dist = math.dist

_LINE_FIELDS = ("line", "start", "end", "feed", "path_mode", "blend_tolerance", "naive_tolerance")
try:
    _LINE_SET = _slot_setters(LineMove, _LINE_FIELDS)
except TypeError:  # not a slots class: use the ordinary constructor
    _LINE_SET = ()


def new_line_move(
    line: int,
    start: tuple,
    end: tuple,
    feed: float,
    mode: PathMode,
    tol: float | None,
    naive: float | None = None,
) -> LineMove:
    """Build a LineMove without the frozen-dataclass ``__init__`` (the parser's hot path).

    Equivalent to ``LineMove(line, start, end, feed, mode, tol, naive)``; it writes the slots
    directly, which is 2-3x faster than the generated ``__init__`` of a frozen dataclass.
    """
    if not _LINE_SET:
        return LineMove(line, start, end, feed, mode, tol, naive)
    obj = object.__new__(LineMove)
    s_line, s_start, s_end, s_feed, s_mode, s_tol, s_naive = _LINE_SET
    s_line(obj, line)
    s_start(obj, start)
    s_end(obj, end)
    s_feed(obj, feed)
    s_mode(obj, mode)
    s_tol(obj, tol)
    s_naive(obj, naive)
    return obj


class BlockError(Exception):
    """A block-level error; ``letter``/``code`` locate the column, ``line`` overrides the line."""

    def __init__(
        self,
        message: str,
        letter: str | None = None,
        code: float | None = None,
        *,
        line: int = 0,
        col: int = 0,
        nth: int = 1,
    ) -> None:
        super().__init__(message)
        self.nth = nth
        self.message = message
        self.letter = letter
        self.code = code
        self.line = line
        self.col = col


class MotionMixin:
    """Targets, moves and offsets; see the module docstring."""

    # -- fast lines -----------------------------------------------------------------------------
    def execute_cam(self, groups: tuple[str | None, ...], line: int) -> bool:
        """Run a ``[G1] [X] [Y] [Z] [F]`` line straight from its regex groups.

        Returns False (nothing done) when the line needs the general path: a NURBS definition
        is open, the machine lacks an axis, or no G1 is active.
        """
        g1, xs, ys, zs, fs = groups
        if (
            not self._cam_ok
            or not self.nurbs.idle
            or self.comp_side
            or self.comp_exit
            or self.diameter_mode
        ):
            return False
        if g1 is None and self.motion != 10:
            return False
        if xs is None and ys is None and zs is None:
            return False
        self.motion = 10
        w: dict[str, float] = {}
        if fs is not None:
            f = float(fs)
            if f < 0.0:
                raise BlockError("Negative f word used", "F")
            self.feed = f
            w["F"] = f
        u = self.unit
        x, y, z = self.pos
        if self.incremental:
            if xs is not None:
                x += float(xs) * u
            if ys is not None:
                y += float(ys) * u
            if zs is not None:
                z += float(zs) * u
        else:
            ox, oy, oz = self._off
            if xs is not None:
                x = float(xs) * u + ox if ox else float(xs) * u
            if ys is not None:
                y = float(ys) * u + oy if oy else float(ys) * u
            if zs is not None:
                z = float(zs) * u + oz if oz else float(zs) * u
        self._feed_move([x, y, z], w, line)
        return True

    def _fast_line(self, w: dict[str, float], line: int) -> None:
        if "F" in w:
            self._set_feed(w["F"])
        pos = self.pos
        u = self.unit
        x, y, z = pos
        if self.incremental:
            if "X" in w:
                x += w["X"] * u
            if "Y" in w:
                y += w["Y"] * u
            if "Z" in w:
                z += w["Z"] * u
        else:
            ox, oy, oz = self._off
            if "X" in w:
                x = w["X"] * u + ox if ox else w["X"] * u
            if "Y" in w:
                y = w["Y"] * u + oy if oy else w["Y"] * u
            if "Z" in w:
                z = w["Z"] * u + oz if oz else w["Z"] * u
        self._feed_move([x, y, z], w, line)

    # -- polar coordinates -----------------------------------------------------------------------
    def _polar(self, w: dict[str, float], groups: dict[int, int]) -> None:
        """Replace LinuxCNC's polar words @ (radius) and ^ (angle, degrees) by X and Y.

        Always in the XY plane, about the program origin. With G91 both add to the current
        point's radius and angle; an @ without ^ keeps the current angle. A G91 canned cycle
        applies the increments at each repeat (``cycle_polar``).
        """
        letter = "@" if "@" in w else "^"
        if groups.get(0) in (100, 280, 300, 920) or groups.get(8) == 431:
            raise BlockError("Polar coordinates can only be used for motion", letter)
        for a in ("X", "Y"):
            if a in w:
                raise BlockError(f"Cannot specify both polar coordinate and {a} word", letter)
        cx, cy, _ = self.program_pos()
        if "^" not in w and cx == 0.0 and cy == 0.0:
            raise BlockError("Must specify angle in polar coordinate if at the origin", "@")
        radius = math.hypot(cx, cy)
        angle = math.degrees(math.atan2(cy, cx))
        incremental = groups[3] == 910 if 3 in groups else self.incremental  # G91 of this block
        if incremental and cx == 0.0 and cy == 0.0:
            raise BlockError(
                "Incremental motion with polar coordinates is indeterminate when at the origin",
                letter,
            )
        if incremental and groups.get(1, self.motion) in CYCLES and self.plane is Plane.XY:
            # LinuxCNC turns each repeat of a G91 cycle by the angle and grows its radius
            self.cycle_polar = (w.pop("@", 0.0), w.pop("^", 0.0))
            w["X"] = w["Y"] = 0.0
            return
        if incremental:
            radius += w.pop("@", 0.0)
            angle += w.pop("^", 0.0)
        else:
            radius = w.pop("@", radius)
            angle = w.pop("^", angle)
        x = radius * math.cos(math.radians(angle))
        y = radius * math.sin(math.radians(angle))
        w["X"], w["Y"] = (x - cx, y - cy) if incremental else (x, y)

    # -- group 0 -----------------------------------------------------------------------------------
    def _nonmodal(self, code: int, w: dict[str, float], line: int) -> None:
        num = self.params.num
        if code == 100:
            self._g10(w)
        elif code in (280, 300):
            base = 5161 if code == 280 else 5181
            given = [a for a in AXES if a in w]
            mid = self._target(w, False)
            self._rapid(mid, line)
            home = list(self.pos)
            for i, a in enumerate(AXES):
                if not given or a in given:
                    home[i] = num.get(base + i, 0.0)
            self._rapid(home, line)
        elif code in (281, 301):
            base = 5161 if code == 281 else 5181
            for i in range(3):
                num[base + i] = self.pos[i]
        elif code == 920:
            if not any(a in w for a in AXES):
                raise BlockError("All axes missing with G52 or G92", "G", 92.0)
            for i, a in enumerate(AXES):
                if a in w:
                    self.g92[i] = self.pos[i] - self.g5x[i] - self.tlo[i] - w[a] * self.unit
                num[5211 + i] = self.g92[i]
            num[5210] = 1.0
        elif code == 921:
            self.g92 = [0.0, 0.0, 0.0]
            for i in range(3):
                num[5211 + i] = 0.0
            num[5210] = 0.0
        elif code == 922:
            self.g92 = [0.0, 0.0, 0.0]
            num[5210] = 0.0
        elif code == 923:
            self.g92 = [num.get(5211 + i, 0.0) for i in range(3)]
            num[5210] = 1.0

    def _g10(self, w: dict[str, float]) -> None:
        if "L" not in w:
            raise BlockError("Line number missing with G10", "G", 10.0)
        lv = w["L"]
        if lv in (1.0, 10.0, 11.0):
            self.g10_tool(int(lv), w)
            return
        if lv not in (2.0, 20.0):
            raise BlockError(f"G10 L{lv:g} is not supported (only L1, L2, L10, L11 and L20)", "L")
        p = w.get("P")
        if p is None or p != round(p) or not 0 <= p <= 9:
            raise BlockError(f"P value out of range (0-9) with G10 L{int(lv)}", "P")
        if "R" in w:
            raise BlockError("G10 rotation R is not supported", "R")
        n = int(p) or self.coord_system
        base = 5221 + 20 * (n - 1)
        num = self.params.num
        for i, a in enumerate(AXES):
            if a in w:
                v = w[a] * self.unit
                if lv == 20.0:
                    v = self.pos[i] - self.g92[i] - self.tlo[i] - v
                num[base + i] = v
        if n == self.coord_system:
            self._select_coord_system(n)

    # -- motion ------------------------------------------------------------------------------------
    def _target(self, w: dict[str, float], g53: bool) -> list[float]:
        pos = self.pos
        end = list(pos)
        u = self.unit
        for i, a in enumerate(AXES):
            v = w.get(a)
            if v is None:
                continue
            if g53:
                end[i] = v * u
            elif self.incremental:
                end[i] = pos[i] + v * u
            else:
                off = self.g5x[i] + self.g92[i] + self.tlo[i]
                end[i] = v * u + off if off else v * u  # keeps -0.0 as LinuxCNC prints it
        return end

    def _motion(self, code: int, w: dict[str, float], line: int, g53: bool, explicit: bool) -> None:
        nurbs = self.nurbs
        if code not in (52, 53):
            nurbs.check_closed(line, code)
        if code not in CYCLES:
            self.cycle_il = None
        if code == 800:
            self.motion = 800
            return
        if self.comp_exit:
            if code in (20, 30):
                raise BlockError(
                    "The move just after exiting cutter compensation mode must be straight, "
                    "not an arc",
                    "G",
                )
            self.comp_exit = False
            if code in (0, 10) and not g53:
                # the exit move ends at the programmed point: axes it does not name keep their
                # programmed (uncompensated) values, as in LinuxCNC
                end = self.comp_target(w)
                self.motion = code
                if code == 0:
                    self._rapid(end, line)
                else:
                    self._feed_move(end, w, line)
                return
        if self.comp_side and code in (0, 10, 20, 30):
            if code in (0, 10):
                self.motion = code
                self.comp_line(code == 0, w, line)
            else:
                self.comp_arc(code == 30, w, line)
                self.motion = code
            return
        if code in (0, 10):
            if g53 and self.incremental:
                raise BlockError("Cannot use G53 incremental", "G", 53.0)
            end = self._target(w, g53)
            if code == 0:
                self.motion = 0
                self._rapid(end, line)
            else:
                self.motion = 10
                self._feed_move(end, w, line)
        elif code in (20, 30):
            self._arc(code == 30, w, line)
            self.motion = code
        elif code in (52, 53):
            nurbs.linuxcnc(code, w, line)
        elif code in (50, 51):
            nurbs.spline(code, w, line)
            self.motion = None  # LinuxCNC: G5 and G5.1 are not modal
        elif code == 62:
            nurbs.fanuc_start(w, line)
            self.motion = 62
        elif code in (700, 710, 720):
            self.g7x_start(code, w, line)  # the interpreter runs the profile next
        else:  # canned cycles (block.py admits only the supported ones)
            self._cycle(code, w, line)
            self.motion = code

    def _rapid(self, end: list[float], line: int) -> None:
        start = self.pos
        if end == start:
            self.pos = end  # same point; keeps a -0.0 as LinuxCNC does
            return
        self.limits.check_line(start, end, line, "Rapid")
        self.items.append(RapidMove(line=line, start=tuple(start), end=tuple(end)))
        self.pos = end

    def feed_for_length(self, length: float, w: dict[str, float], what: str) -> float:
        """Feed [mm/s] of a move of ``length`` mm under the active feed mode."""
        if self.inverse_time:
            if "F" not in w:
                raise BlockError(f"F word missing with inverse time {what} move", "G")
            f = w["F"]
            if f <= 0:
                raise BlockError(f"Zero F word with inverse time {what} move", "F")
            return length * f / 60.0
        if self.feed == 0.0:
            if what == "G1":
                raise BlockError("Cannot do G1 with zero feed rate", "G", 1.0)
            raise BlockError("Cannot make arc with zero feed rate", "G")
        return self.feed * self.unit / 60.0

    def _feed_move(self, end: list[float], w: dict[str, float], line: int) -> None:
        start = self.pos
        x0, y0, z0 = start
        x1, y1, z1 = end
        dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if self.inverse_time or self.feed == 0.0:
            feed = self.feed_for_length(length, w, "G1")  # raises on a zero feed
        else:
            feed = self.feed * self.unit / 60.0
        if length == 0.0:
            self.pos = end
            return
        if self.limits.enabled:
            self.limits.check_line(start, end, line, "Linear")
        a, b, items, rec = tuple(start), tuple(end), self.items, self.straight
        move = new_line_move(line, a, b, feed, self.path_mode, self.blend_tol, self.naive_tol)
        # the columnar record (program.StraightRecord): index, chord, coordinate sum, feed
        rec.values.extend((len(items), _dist(a, b), x0 + y0 + z0 + x1 + y1 + z1, feed))
        rec.moves.append(move)
        items.append(move)
        self.pos = end

    def _arc(self, ccw: bool, w: dict[str, float], line: int) -> None:
        plane = self.plane
        i1, i2, i3 = plane.value
        l1, l2, l3 = _PLANE_LETTERS[plane]
        turns = 1
        if "P" in w:
            p = w["P"]
            if p < 1:
                raise BlockError("P value should be 1 or greater with G2 or G3", "P")
            if p != round(p):
                raise BlockError("P value not an integer with M19 G2 or G3", "P")
            turns = int(p)
        has_r = "R" in w
        has_ijk = "I" in w or "J" in w or "K" in w
        if not has_r and not has_ijk:
            raise BlockError("R I J K words all missing for arc", "G")
        if has_r and has_ijk:
            raise BlockError("Mixed radius IJK format for arc", "R")
        self.feed_for_length(1.0, w, "arc")
        pname = _PLANE_NAMES[plane]
        if has_ijk and l3 in w:
            raise BlockError(f"{l3} word given for arc in {pname} plane", l3)
        a1, a2 = AXES[i1], AXES[i2]
        if has_r and a1 not in w and a2 not in w:
            raise BlockError(f"{a1} and {a2} words missing for arc in {pname} plane", "G")
        turns = turns if ccw else -turns
        start = self.pos
        end = self._target(w, False)
        s1, s2, e1, e2 = start[i1], start[i2], end[i1], end[i2]
        u = self.unit
        try:
            if has_r:
                tol = 0.005 if u == 1.0 else 0.0005 * INCH
                c1, c2 = center_from_radius(s1, s2, e1, e2, w["R"] * u, ccw, tol)
            else:
                if self.ijk_incremental:
                    c1 = s1 + w.get(l1, 0.0) * u
                    c2 = s2 + w.get(l2, 0.0) * u
                else:
                    for let in (l1, l2):
                        if let not in w:
                            raise BlockError(f"{let} word missing in absolute center arc", "G")
                    off = self._off
                    c1 = w[l1] * u + off[i1]
                    c2 = w[l2] * u + off[i2]
                abs_tol = (0.02 if u == 1.0 else 0.002 * INCH) * math.sqrt(2.0)
                bad = check_center(s1, s2, e1, e2, c1, c2, abs_tol)
                if bad is not None:
                    detail = self._arc_detail(plane, start, end, c1, c2)
                    raise BlockError(bad[0] + detail + bad[1], "G")
        except ArcSpecError as exc:
            raise BlockError(str(exc), "R" if has_r else "G") from None
        total = sweep(s1, s2, e1, e2, c1, c2, turns)
        r = math.hypot(s1 - c1, s2 - c2)
        rise = end[i3] - start[i3]
        length = math.hypot(r * total, rise)
        feed = self.feed_for_length(length, w, "arc")
        center = [0.0, 0.0, 0.0]
        center[i1], center[i2], center[i3] = c1, c2, start[i3]
        r_max = max(r, math.hypot(e1 - c1, e2 - c2))
        (lo1, hi1), (lo2, hi2) = arc_bounds(s1, s2, c1, c2, r_max, total)
        lo, hi = [0.0] * 3, [0.0] * 3
        lo[i1], hi[i1], lo[i2], hi[i2] = lo1, hi1, lo2, hi2
        lo[i3], hi[i3] = min(start[i3], end[i3]), max(start[i3], end[i3])
        self.limits.check_box(lo, hi, line, "Circular")
        self.items.append(
            ArcMove(
                line=line,
                start=tuple(start),
                end=tuple(end),
                center=tuple(center),
                normal=_NORMALS[plane],
                turns=turns,
                feed=feed,
                path_mode=self.path_mode,
                blend_tolerance=self.blend_tol,
            )
        )
        self.pos = end

    def _arc_detail(self, plane: Plane, start, end, c1: float, c2: float) -> str:
        i1, i2, _ = plane.value
        off = self._off
        u = self.unit
        a1, a2 = AXES[i1], AXES[i2]

        def prog(v: float, k: int) -> float:
            return (v - off[k]) / u if off[k] else v / u

        def pt(p1: float, p2: float) -> str:
            return f"({a1}{prog(p1, i1):.4f},{a2}{prog(p2, i2):.4f})"

        return f" start={pt(start[i1], start[i2])} center={pt(c1, c2)} end={pt(end[i1], end[i2])}"
