"""Canned cycles G73, G81, G82, G83, G85, G86, G88, G89 (G80 cancels), as LinuxCNC expands them.

``CycleMixin`` is mixed into :class:`cnc_emu.gcode.block.BlockExecutor`. A cycle works in the
active plane with LinuxCNC's axis roles: in G17 the hole is at (X, Y) and drilled along Z; in G18
at (Z, X) along Y; in G19 at (Y, Z) along X. The expansion follows LinuxCNC's ``convert_cycle``:

- R (retract plane) and the bottom are sticky while the same cycle stays active, as are P (dwell)
  and Q (peck); L repeats the cycle (with G91 each repeat moves by the X/Y increment).
- G91: the bottom is relative to R; polar words (@, ^) turn and stretch each repeat.
- G98 retracts to the initial level: the height where the first block of the cycles started
  (kept across a change of cycle, forgotten at G80 or any other motion); with G91, R is relative
  to that level.
- Below the R plane, the first move is a rapid up to R. Each hole: a rapid across (at the
  current height when it is above R, else at the clear height), a rapid down to R, the cycle's
  moves, then the retract to R (G99) or to the initial level (G98).
- G73 retracts 0.010 in (0.254 mm) after each peck; G83 retracts to R and comes back down to
  0.010 in above the previous depth.
- The feeds of a cycle run in exact-path mode (G61), as LinuxCNC switches to CANON_EXACT_PATH.

G88 differs on purpose: LinuxCNC stops the program at the bottom for the operator to jog out; here
the pause is an event and the spindle then retracts with a rapid to the clear height. G84 and
G87 are not supported.
"""

from __future__ import annotations

import math

from cnc_emu.gcode.modal import Plane
from cnc_emu.gcode.moves import BlockError
from cnc_emu.gcode.program import Dwell, EventKind, PathMode

_RAPID_DELTA_INCH = 0.010  # LinuxCNC's G83_RAPID_DELTA: 0.010 in above the last peck
_PLANE_AXES = {Plane.XY: ("X", "Y", "Z"), Plane.XZ: ("Z", "X", "Y"), Plane.YZ: ("Y", "Z", "X")}
_PLANE_NAME = {Plane.XY: "xy", Plane.XZ: "xz", Plane.YZ: "yz"}
_P_CYCLES = {820: "G82", 860: "G86", 880: "G88", 890: "G89"}
_Q_CYCLES = {730: "G73", 830: "G83"}


class CycleMixin:
    """See the module docstring."""

    def _cycle_point(self, a: float, b: float, c: float) -> list[float]:
        """Machine mm of a point given by its plane coordinates (aa, bb, cc) in program units."""
        aa, bb, cc = _PLANE_AXES[self.plane]
        prog = {aa: a, bb: b, cc: c}
        off = self._off
        u = self.unit
        return [prog[ax] * u + off[i] for i, ax in enumerate(("X", "Y", "Z"))]

    def _cycle(self, code: int, w: dict[str, float], line: int) -> None:
        """Run one block of canned cycle ``code`` (G73 = 730, G81 = 810, ...)."""
        plane = self.plane
        la, lb, lc = _PLANE_AXES[plane]
        same = self.motion == code
        if "R" in w:
            r_word = w["R"]
        elif same:
            r_word = self.cycle_r
        else:
            raise BlockError("R clearance plane unspecified in cycle", "G", code / 10.0)
        repeats = 1
        if "L" in w:
            lv = w["L"]
            if lv != round(lv):
                raise BlockError("Non integer value for integer", "L")
            if lv == 0:
                raise BlockError("Cannot do zero repeats of cycle", "L")
            repeats = int(lv) if lv != -1 else 1
        if lc in w:
            cc_word = w[lc]
        elif same:
            cc_word = self.cycle_cc
        else:
            raise BlockError(
                f"{lc} value unspecified in {_PLANE_NAME[plane]} plane canned cycle",
                "G",
                code / 10.0,
            )
        prog = self.program_pos()
        idx = {"X": 0, "Y": 1, "Z": 2}
        cur_a, cur_b, cur_c = prog[idx[la]], prog[idx[lb]], prog[idx[lc]]
        if self.cycle_il is None:  # the initial level: where the first cycle block started
            self.cycle_il = cur_c
        base = self.cycle_il
        if self.incremental:
            inc_a, inc_b = w.get(la, 0.0), w.get(lb, 0.0)
            r = r_word + base
            cc = r + cc_word
            a, b = cur_a, cur_b
        else:
            inc_a = inc_b = 0.0
            r, cc = r_word, cc_word
            a, b = w.get(la, cur_a), w.get(lb, cur_b)
        if r < cc:
            raise BlockError(
                f"R less than {lc} in cycle in {_PLANE_NAME[plane].upper()} plane", "R"
            )
        if self.inverse_time:
            raise BlockError("Cannot use inverse time feed with canned cycles", "G", code / 10.0)
        if self.feed == 0.0:
            raise BlockError("Cannot feed with zero feed rate", "G", code / 10.0)
        p = q = 0.0
        if code in _P_CYCLES:
            pw = w.get("P", -1.0)
            if pw < 0:
                if not same:
                    raise BlockError(f"Dwell time P word missing with {_P_CYCLES[code]}", "G")
                pw = self.cycle_p
            p = pw
        if code in _Q_CYCLES:
            qw = w.get("Q", -1.0)
            if qw == -1.0:
                if not same:
                    raise BlockError(f"Q word missing with {_Q_CYCLES[code]}", "G")
                qw = self.cycle_q
            if qw <= 0.0:
                raise BlockError("Negative or zero q value used", "Q")
            q = qw
        if code in (860, 880) and self.spindle == "off":
            raise BlockError(f"Spindle not turning in {_P_CYCLES[code]}", "G", code / 10.0)
        polar, self.cycle_polar = self.cycle_polar, None
        rapid_delta = _RAPID_DELTA_INCH * (25.4 if self.unit == 1.0 else 1.0)
        saved_mode = (self.path_mode, self.blend_tol)
        self.path_mode, self.blend_tol = PathMode.EXACT_PATH, None
        try:
            if base < r:  # below the R plane: straight up to it first
                self._rapid(self._cycle_point(cur_a, cur_b, r), line)
                base = cur_c = r
            clear = r if self.retract_r_plane else base
            # across at the current height when it is above R, else at the clear height
            height = cur_c if cur_c > r else clear
            for _ in range(repeats):
                a += inc_a
                b += inc_b
                if polar is not None:
                    if a == 0.0 and b == 0.0:
                        raise BlockError(
                            "Incremental motion with polar coordinates is indeterminate when at "
                            "the origin",
                            "G",
                            code / 10.0,
                        )
                    radius = math.hypot(a, b) + polar[0]
                    theta = math.atan2(b, a) + math.radians(polar[1])
                    a, b = radius * math.cos(theta), radius * math.sin(theta)
                self._rapid(self._cycle_point(a, b, height), line)
                if height != r:
                    self._rapid(self._cycle_point(a, b, r), line)
                self._cycle_body(code, a, b, r, clear, cc, p, q, rapid_delta, w, line)
                height = clear
        finally:
            self.path_mode, self.blend_tol = saved_mode
        self.cycle_r = r_word
        self.cycle_cc = cc_word
        if code in _P_CYCLES:
            self.cycle_p = p
        if code in _Q_CYCLES:
            self.cycle_q = q

    def _cycle_body(
        self,
        code: int,
        a: float,
        b: float,
        r: float,
        clear: float,
        bottom: float,
        p: float,
        q: float,
        rapid_delta: float,
        w: dict[str, float],
        line: int,
    ) -> None:
        """The moves of one hole, from the R plane back to the clear height."""

        def feed(c: float) -> None:
            self._feed_move(self._cycle_point(a, b, c), w, line)

        def rapid(c: float) -> None:
            self._rapid(self._cycle_point(a, b, c), line)

        if code in (730, 830):
            depth = r - q
            while depth > bottom:
                feed(depth)
                if code == 830:
                    rapid(r)
                rapid(depth + rapid_delta)
                depth -= q
            feed(bottom)
            rapid(clear)
            return
        feed(bottom)
        if code in (820, 860, 880, 890):
            self.items.append(Dwell(line=line, seconds=p))
        if code in (810, 820):
            rapid(clear)
        elif code == 850:
            feed(r)
            rapid(clear)
        elif code == 890:
            feed(clear)
        else:  # G86, G88: stop the spindle at the bottom
            state = self.spindle
            self._event(line, EventKind.SPINDLE, {"state": "off", "speed": self.speed})
            if code == 880:  # LinuxCNC: program stop; the operator jogs out, then cycle start
                self._event(line, EventKind.PAUSE, {"optional": False})
                self._event(line, EventKind.SPINDLE, {"state": state, "speed": self.speed})
                rapid(clear)
                return
            rapid(clear)
            self._event(line, EventKind.SPINDLE, {"state": state, "speed": self.speed})
