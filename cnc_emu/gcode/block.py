"""Execution of one RS274/NGC block: modal state, offsets, motion, events (LinuxCNC order).

State is kept in mm and machine coordinates; words are scaled by the active units on entry.
The order of execution inside a block follows LinuxCNC: comments/messages, feed mode, F, S, T,
M6, spindle, coolant, dwell, plane, units, cutter compensation, tool length, coordinate system,
path control, distance mode, G10/G28/G30/G92, motion, stops.
"""

from __future__ import annotations

from cnc_emu.config import MachineConfig
from cnc_emu.gcode.compensation import CompMixin
from cnc_emu.gcode.control import Params
from cnc_emu.gcode.cycles import CycleMixin
from cnc_emu.gcode.expr import ExprError
from cnc_emu.gcode.lathe import G7X, LatheCycleMixin
from cnc_emu.gcode.lexer import ParsedLine, evaluate
from cnc_emu.gcode.limits import SoftLimits
from cnc_emu.gcode.modal import (
    COORD_SYSTEMS,
    CYCLES,
    G_GROUPS,
    G_UNSUPPORTED,
    M_GROUPS,
    Plane,
    g_name,
)
from cnc_emu.gcode.moves import AXES, AXIS_SET, INCH, BlockError, MotionMixin
from cnc_emu.gcode.nurbs_modes import NurbsModes
from cnc_emu.gcode.program import Dwell, Event, EventKind, PathMode, StraightRecord
from cnc_emu.gcode.tooling import ToolMixin
from cnc_emu.gcode.tools import ToolTable

__all__ = ["BlockError", "BlockExecutor"]
_FAST_OK = frozenset("XYZFN")
_NURBS_OK = frozenset("KXYZRN")
_PLAIN = frozenset("XYZKRIJ")  # value words without a read-time check
# Checked by LinuxCNC while reading the line, before later words are looked at.
_READ_CHECKED = {
    "F": "Negative f word used",
    "S": "Negative spindle speed used",
    "T": "Negative tool id (tool not found)",
}
_READ_MIN = {"H": "Negative h word used"}  # below -1 (-1 reads as "no H")
ALLOWED_LETTERS = frozenset("DFGHIJKLMNPQRSTXYZ@^")  # D, H: rejected as unused below


class BlockExecutor(MotionMixin, ToolMixin, CycleMixin, CompMixin, LatheCycleMixin):
    """Modal state machine of the interpreter; appends canonical items to ``items``."""

    def __init__(
        self, params: Params, machine: MachineConfig | None, tools: ToolTable | None = None
    ) -> None:
        self.params = params
        self.tools = tools.copy() if tools is not None else ToolTable()  # G10 L1 writes here
        self.has_table = tools is not None
        self.items: list = []
        self.straight = StraightRecord()  # the G1 moves, as appended (moves.py _feed_move)
        self.limits = SoftLimits(machine)
        absent = set(self.limits.absent_axes)  # words for these take the checked slow path
        self._fast_ok = _FAST_OK - absent
        self._nurbs_ok = _NURBS_OK - absent
        self._cam_ok = not absent
        self.pos = [0.0, 0.0, 0.0]  # [mm] machine coordinates
        self.g5x = [0.0, 0.0, 0.0]  # [mm] active G54.. offset
        self.g92 = [0.0, 0.0, 0.0]  # [mm]
        self.tlo = [0.0, 0.0, 0.0]  # [mm] tool length offset (G43..)
        self.coord_system = 1
        self.unit = 1.0  # mm per program unit
        self.incremental = False
        self.ijk_incremental = True
        self.inverse_time = False
        self.plane = Plane.XY
        self.motion: int | None = None  # no motion mode at start-up, as LinuxCNC
        self.feed = 0.0  # F value in program units per minute
        self.speed = 0.0
        self.spindle = "off"
        self.tool = 0
        self.selected_tool = 0
        self.mist = False
        self.flood = False
        self.path_mode = PathMode.BLEND
        self.blend_tol: float | None = None
        self.naive_tol: float | None = None  # G64 Q; None = as P
        self.ended = False
        self.retract_r_plane = True  # G99, rs274's start-up retract mode (G98: False)
        self.cycle_r = self.cycle_cc = self.cycle_p = self.cycle_q = 0.0  # sticky cycle words
        self.cycle_il: float | None = None  # G98's initial level (program units)
        self.cycle_polar: tuple[float, float] | None = None  # G91 @ ^ increments of a cycle
        self.nurbs = NurbsModes(self)
        self.comp_reset()
        self.diameter_mode = False  # G7: X words are diameters (lathe); G8: radius (default)
        self.css = False  # G96 constant surface speed
        for k in range(5221, 5221 + 20 * 9, 20):
            for j in range(3):
                params.num.setdefault(k + j, 0.0)
        params.num[5220] = 1.0
        self.update_tool_params()

    # -- parameters the interpreter exposes --------------------------------------------------------
    def special_param(self, name: str) -> float | None:
        """LinuxCNC's predefined read-only named parameters (a subset)."""
        prog = self.program_pos()
        table = {
            "_x": prog[0],
            "_y": prog[1],
            "_z": prog[2],
            "_feed": self.feed,
            "_rpm": self.speed,
            "_metric": 1.0 if self.unit == 1.0 else 0.0,
            "_imperial": 0.0 if self.unit == 1.0 else 1.0,
            "_absolute": 0.0 if self.incremental else 1.0,
            "_incremental": 1.0 if self.incremental else 0.0,
            "_coord_system": float(self.coord_system),
            "_current_tool": float(self.tool),
            "_selected_tool": float(self.selected_tool),
            "_value": 0.0,
            "_value_returned": 0.0,
        }
        return table.get(name)

    @property
    def _off(self) -> tuple[float, float, float]:
        a, b, t = self.g5x, self.g92, self.tlo
        return (a[0] + b[0] + t[0], a[1] + b[1] + t[1], a[2] + b[2] + t[2])

    def program_pos(self) -> list[float]:
        """Current position in program coordinates and units."""
        off = self._off
        return [(self.pos[i] - off[i]) / self.unit for i in range(3)]

    # -- entry points ------------------------------------------------------------------------------
    def execute_fast(self, words: list[tuple[str, str]], line: int) -> None:
        """Run a plain line of letter/number words (no expressions, comments or O-words)."""
        w: dict[str, float] = {}
        g: list[float] = []
        m: list[float] = []
        for k, (letter, num) in enumerate(words):
            if letter in _PLAIN:  # the common case first: axis and value words
                if letter in w:
                    raise BlockError(f"Multiple {letter} words on one line", letter, nth=2)
                w[letter] = float(num)
            elif letter == "G":
                g.append(float(num))
            elif letter == "M":
                m.append(float(num))
            elif letter == "N":
                if k:
                    raise BlockError("Bad character 'n' used", "N")
            elif letter in w:
                raise BlockError(f"Multiple {letter} words on one line", letter, nth=2)
            else:
                v = w[letter] = float(num)
                if v < 0.0 and letter in _READ_CHECKED:
                    raise BlockError(_READ_CHECKED[letter], letter)
                if v < -1.0 and letter in _READ_MIN:
                    raise BlockError(_READ_MIN[letter], letter)
        if not g and not m and self.nurbs.active and "K" in w and self._nurbs_ok.issuperset(w):
            self.nurbs.continue_block(w, {}, line)
            return
        if (
            not m
            and w
            and self._fast_ok.issuperset(w)
            and self.nurbs.idle
            and not (self.comp_side or self.comp_exit or self.diameter_mode)
        ):
            if not g:
                if self.motion == 10:
                    self._fast_line(w, line)
                    return
            elif len(g) == 1 and g[0] == 1.0:
                self.motion = 10
                self._fast_line(w, line)
                return
        self._block(w, g, m, line, ())

    def execute(self, pl: ParsedLine, line: int) -> None:
        """Run one lexed line."""
        w: dict[str, float] = {}
        g: list[float] = []
        m: list[float] = []
        params = self.params
        for letter, value, col in pl.words:
            try:
                v = evaluate(value, params)
            except ExprError as exc:
                raise BlockError(str(exc), col=col) from None
            if letter == "G":
                g.append(v)
            elif letter == "M":
                m.append(v)
            elif letter in w:
                raise BlockError(f"Multiple {letter} words on one line", col=col)
            else:
                w[letter] = v
                if v < 0.0 and letter in _READ_CHECKED:
                    raise BlockError(_READ_CHECKED[letter], col=col)
                if v < -1.0 and letter in _READ_MIN:
                    raise BlockError(_READ_MIN[letter], col=col)
        settings = []
        for target, value, col in pl.assigns:
            try:
                v = evaluate(value, params)
                t = target if isinstance(target, str | float) else evaluate(target, params)
            except ExprError as exc:
                raise BlockError(str(exc), col=col) from None
            settings.append((t, v, col))
        for t, v, col in settings:
            try:
                if isinstance(t, str):
                    params.set_named(t, v)
                else:
                    params.set_num(t, v)
            except ExprError as exc:
                raise BlockError(str(exc), col=col) from None
        if w or g or m or pl.messages:
            self._block(w, g, m, line, pl.messages)

    def finish(self, line: int) -> None:
        """End of program text: no NURBS definition may be left open, no gouge unreported."""
        self.nurbs.check_closed(line)
        self.comp_flush()

    # -- the general block -------------------------------------------------------------------------
    def _block(
        self,
        w: dict[str, float],
        gs: list[float],
        ms: list[float],
        line: int,
        messages: tuple[str, ...] | list[str],
    ) -> None:
        for letter in w:
            if letter not in ALLOWED_LETTERS:
                if letter in "ABC":
                    raise BlockError(f"Axis {letter} is not supported (only X, Y, Z)", letter)
                if letter == "E":
                    if 700 in [round(v * 10.0) for v in gs]:
                        continue  # G70's ending distance
                    raise BlockError("E word with no G70, G76, M66, M67 or M68 to use it", "E")
                raise BlockError(f"Bad character '{letter.lower()}' used", letter)
        groups: dict[int, int] = {}
        for v in gs:
            code = round(v * 10.0)
            if abs(v * 10.0 - code) > 1e-6 or code not in G_GROUPS:
                raise BlockError("Unknown g code used", "G", v)
            grp = G_GROUPS[code]
            if grp == 1 and 800 in (code, groups.get(1)) and 1 in groups:
                # LinuxCNC lets G80 share a block with another motion code, which wins
                groups[1] = code if code != 800 else groups[1]
                continue
            if grp in groups:
                raise BlockError("Two g codes used from same modal group", "G", v)
            if code in G_UNSUPPORTED:
                raise BlockError(f"{g_name(code)} is not supported by this interpreter", "G", v)
            groups[grp] = code
        mgroups: dict[int, int] = {}
        coolant: set[int] = set()
        for v in ms:
            code = round(v)
            if v != code or code not in M_GROUPS:
                raise BlockError("Unknown m code used", "M", v)
            grp = M_GROUPS[code]
            if grp in mgroups:
                raise BlockError("Two m codes used from same modal group", "M", v)
            mgroups[grp] = code
            if grp == 8:
                coolant.add(code)
        lathe = groups.get(15)
        if lathe is not None:
            self.diameter_mode = lathe == 70
        if self.diameter_mode and "X" in w and not (groups.get(0) == 100 and w.get("L", 0) < 2):
            w["X"] = w["X"] / 2.0  # G7: the X word is a diameter (LinuxCNC halves it)
        if "@" in w or "^" in w:
            self._polar(w, groups)
        self.check_machine_axes(w)
        nurbs = self.nurbs
        if nurbs.active and nurbs.consumes(w, groups, mgroups):
            for msg in messages:
                self._event(line, EventKind.MESSAGE, {"text": msg})
            nurbs.continue_block(w, groups, line)
            return
        if "K" in w and self.motion == 62 and 1 not in groups and self.plane is Plane.XY:
            raise BlockError("G6.2 NURBS: K word after the curve is complete (too many knots)", "K")
        self._check_word_use(w, groups, mgroups, self._motion_to_be(w, groups, strict=False))
        if self.comp_side and groups.get(7) != 400:
            self._comp_rules(w, groups, mgroups)
        for msg in messages:
            self._event(line, EventKind.MESSAGE, {"text": msg})
        # feed mode, F, S, T
        fm = groups.get(5)
        if fm is not None:
            inv = fm == 930
            if inv != self.inverse_time:
                self.inverse_time = inv
                self.feed = 0.0
        if "F" in w:
            self._set_feed(w["F"])
        sm = groups.get(14)
        if sm is not None:
            self.css = sm == 960
        if "S" in w:
            if w["S"] < 0:
                raise BlockError("Negative spindle speed used", "S")
            self.speed = w["S"]
            if self.spindle != "off" and 7 not in mgroups and sm is None:
                self._event(line, EventKind.SPINDLE, {"state": self.spindle, "speed": self.speed})
        if sm is not None:  # G96 S surface speed [m/min or ft/min], D max rpm; G97 S rpm
            data = {"state": self.spindle, "speed": self.speed, "css": self.css}
            if self.css and "D" in w:
                data["max_rpm"] = w["D"]
            self._event(line, EventKind.SPINDLE, data)
        if "T" in w:
            self.select_tool(w["T"], line)
        tc = mgroups.get(6)
        if tc is not None:
            self.change_tool(tc, w, line)
        sp = mgroups.get(7)
        if sp is not None:
            self.spindle = {3: "cw", 4: "ccw", 5: "off"}[sp]
            self._event(line, EventKind.SPINDLE, {"state": self.spindle, "speed": self.speed})
        if coolant:
            if 9 in coolant:
                self.mist = self.flood = False
            else:
                self.mist = self.mist or 7 in coolant
                self.flood = self.flood or 8 in coolant
            self._event(line, EventKind.COOLANT, {"mist": self.mist, "flood": self.flood})
        g0 = groups.get(0)
        if g0 == 40:
            if "P" not in w or w["P"] < 0:  # LinuxCNC reads a negative P as missing
                raise BlockError("Dwell time missing with G4", "G", 4.0)
            self.items.append(Dwell(line=line, seconds=w["P"]))
        plane = groups.get(2)
        if plane is not None:
            self.plane = {170: Plane.XY, 180: Plane.XZ, 190: Plane.YZ}[plane]
        units = groups.get(6)
        if units is not None:
            self.unit = INCH if units == 200 else 1.0
        cc = groups.get(7)
        if cc is not None:
            self.cutter_comp(cc, w)
        tl = groups.get(8)
        if tl is not None:
            self.tool_length(tl, w)
        cs = groups.get(12)
        if cs is not None:
            self._select_coord_system(COORD_SYSTEMS[cs])
        pm = groups.get(13)
        if pm is not None:
            self._path_control(pm, w)
        rm = groups.get(10)
        if rm is not None:
            self.retract_r_plane = rm == 990
        dm = groups.get(3)
        if dm == 910 and self.g7x is not None:
            raise BlockError(
                "G91 inside a G7x profile is not supported by this interpreter", "G", 91.0
            )
        if dm is not None:
            self.incremental = dm == 910
        am = groups.get(4)
        if am is not None:
            self.ijk_incremental = am == 911
        motion_code = self._motion_to_be(w, groups)
        if g0 is not None and g0 != 40 and g0 != 530:
            self._nonmodal(g0, w, line)
        if motion_code is not None:
            self._motion(motion_code, w, line, g0 == 530, groups.get(1) is not None)
        stop = mgroups.get(4)
        if stop is not None:
            if stop in (0, 60):
                self._event(line, EventKind.PAUSE, {"optional": False})
            elif stop == 1:
                self._event(line, EventKind.PAUSE, {"optional": True})
            else:
                self.nurbs.check_closed(line)
                self.comp_flush()
                self.comp_reset()  # M2/M30 turn compensation off, as LinuxCNC's reset
                self._event(line, EventKind.PROGRAM_END, {"code": f"M{stop}"})
                self.ended = True

    def _motion_to_be(
        self, w: dict[str, float], groups: dict[int, int], strict: bool = True
    ) -> int | None:
        """The motion code this block runs (explicit or modal), with LinuxCNC's axis checks.

        With ``strict=False`` the checks are skipped (None where strict would raise).
        """
        motion_code = groups.get(1)
        has_axes = not AXIS_SET.isdisjoint(w)
        g0 = groups.get(0)
        if not strict:
            if (
                motion_code is None
                and has_axes
                and g0 not in (100, 280, 300, 920)
                and groups.get(8) != 431
            ):
                motion_code = self.motion if self.motion != 800 else None
            return motion_code
        if motion_code == 800 and has_axes:
            raise BlockError("Cannot use axis values with G80", next(a for a in AXES if a in w))
        g0_uses_axes = g0 in (100, 280, 300, 920)
        if g0_uses_axes and motion_code is not None and has_axes:
            raise BlockError("Cannot use two g codes that both use axis values", "G")
        if motion_code is None and has_axes and not g0_uses_axes and groups.get(8) != 431:
            if self.motion is None:
                raise BlockError("Cannot use axis values without a g code that uses them", "X")
            if self.motion == 800:
                raise BlockError("Cannot use axis values with G80", next(a for a in AXES if a in w))
            motion_code = self.motion
        if g0 == 530 and motion_code not in (0, 10):
            raise BlockError("Must use G0 or G1 with G53", "G", 53.0)
        return motion_code

    @staticmethod
    def _check_word_use(
        w: dict[str, float], groups: dict[int, int], mgroups: dict[int, int], motion: int | None
    ) -> None:
        """LinuxCNC rejects words that no code of the block uses (its wording)."""
        g0 = groups.get(0)
        arc = motion in (20, 30)
        blend = groups.get(13) == 640
        cycle = motion in CYCLES
        g7x = groups.get(1) in G7X
        dwell_cycle = motion in (820, 860, 880, 890)
        if groups.get(1) in CYCLES and AXIS_SET.isdisjoint(w):
            raise BlockError("All axes missing with motion code", "G", groups[1] / 10.0)
        if "L" in w and not (g0 == 100 or motion == 52 or cycle or groups.get(7) in (411, 421)):
            raise BlockError(
                "L word with no G10, cutter compensation, canned cycle, digital/analog input, "
                "M98 or NURBS code",
                "L",
            )
        if "P" in w and not (
            arc or motion in (50, 52, 62, 700) or g0 in (40, 100) or blend or dwell_cycle
        ):
            raise BlockError(
                "P word with no G2 G3 G4 G10 G64 G5 G5.2 G76 G82 G86 G88 G89 or M50 M51 M52 M53 "
                "M62 M63 M64 M65 M66 M98 or user M code to use it",
                "P",
            )
        if "I" in w and not (arc or motion in (50, 51, 710, 720) or g0 == 100):
            raise BlockError(
                "I word with no G2, G3, G5, G5.1, G10, G33.1, G76, or G87 to use it", "I"
            )
        if "J" in w and not (arc or motion in (50, 51) or g0 == 100):
            raise BlockError("J word with no G2, G3, G5, G5.1, G10, G76 or G87 to use it", "J")
        if "K" in w and not (arc or motion == 62):
            raise BlockError("K word with no G2, G3, G33, G33.1, G76, or G87 to use it", "K")
        if "Q" in w and not (
            g0 == 100 or blend or motion in (50, 730, 830) or mgroups.get(6) == 61 or g7x
        ):
            raise BlockError(
                "Q word with no G5, G10, G64, G73, G76, G83, M19, M66, M67, M68 or user M code "
                "that uses it",
                "Q",
            )
        if "H" in w and groups.get(8) not in (430, 432):
            raise BlockError("H word with no G43 or G76 to use it", "H")
        if (
            "D" in w
            and groups.get(7) not in (410, 420, 411, 421)
            and groups.get(14) != 960
            and not g7x
        ):
            raise BlockError(
                "D word with no G41, G41.1, G42, G42.1, G71, G71.1, G71.2 or G96 to use it", "D"
            )
        if "R" in w and not (arc or motion in (62, 710, 720) or g0 == 100 or cycle):
            raise BlockError("R word with no g code that uses it", "R")

    def _comp_rules(
        self, w: dict[str, float], groups: dict[int, int], mgroups: dict[int, int]
    ) -> None:
        """What LinuxCNC refuses while cutter radius compensation stays on in this block."""
        g0 = groups.get(0)
        if 2 in groups:
            raise BlockError("Cannot change planes with cutter radius compensation on", "G")
        if 12 in groups:
            raise BlockError(
                "Cannot change coordinate systems with cutter radius compensation on", "G"
            )
        if 8 in groups:
            raise BlockError("Cannot change tool offset with cutter radius compensation on", "G")
        if 10 in groups:
            raise BlockError("Cannot change retract mode with cutter radius compensation on", "G")
        if mgroups.get(6) is not None:
            raise BlockError("Cannot change tools with cutter radius compensation on", "M")
        if g0 in (280, 300):
            raise BlockError("Cannot use g28 or g30 with cutter radius comp", "G", g0 / 10.0)
        if g0 == 530:
            raise BlockError("Cannot use g53 with cutter radius comp", "G", 53.0)
        if g0 in (920, 921, 922, 923) or (g0 == 100 and w.get("L") in (2.0, 20.0)):
            raise BlockError("Cannot change axis offsets with cutter radius comp", "G")
        motion = self._motion_to_be(w, groups, strict=False)
        if motion in CYCLES:
            raise BlockError("Cannot use canned cycles with cutter compensation on", "G")
        if motion in (50, 51, 52, 53, 62):
            raise BlockError("Cannot convert spline with cutter radius compensation", "G")

    def check_machine_axes(self, w: dict[str, float]) -> None:
        """An axis that the machine config does not have cannot be programmed."""
        for a in self.limits.absent_axes:
            if a in w:
                raise BlockError(f"Axis {a} is not configured on this machine", a)

    def _event(self, line: int, kind: EventKind, data: dict) -> None:
        self.items.append(Event(line=line, event=kind, data=data))

    def _set_feed(self, f: float) -> None:
        if f < 0:
            raise BlockError("Negative f word used", "F")
        self.feed = f

    def _path_control(self, code: int, w: dict[str, float]) -> None:
        if code == 610:
            self.path_mode, self.blend_tol, self.naive_tol = PathMode.EXACT_PATH, None, None
        elif code == 611:
            self.path_mode, self.blend_tol, self.naive_tol = PathMode.EXACT_STOP, None, None
        else:
            self.path_mode = PathMode.BLEND
            # G64 without P, or with a negative P as LinuxCNC allows: blend without a tolerance
            p = w.get("P", -1.0)
            self.blend_tol = p * self.unit if p >= 0 else None
            q = w.get("Q", -1.0)
            self.naive_tol = q * self.unit if q >= 0 else None

    def _select_coord_system(self, n: int) -> None:
        base = 5221 + 20 * (n - 1)
        self.coord_system = n
        self.params.num[5220] = float(n)
        self.g5x = [self.params.num.get(base + j, 0.0) for j in range(3)]
