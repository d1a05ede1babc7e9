"""Tools of the block executor: T, M6, M61, G43/G43.1/G43.2/G49, G10 L1/L10/L11, #5400..#5413.

``ToolMixin`` is mixed into :class:`cnc_emu.gcode.block.BlockExecutor`. The tool length offset
``tlo`` (mm, X Y Z) is part of the offset from program to machine coordinates, as in LinuxCNC's
canon layer: machine = program x units + G5x + G92 + tool offset. Messages are LinuxCNC's.
"""

from __future__ import annotations

from cnc_emu.gcode.moves import AXES, BlockError
from cnc_emu.gcode.program import EventKind
from cnc_emu.gcode.tools import Tool, ToolTable, with_values

_LINEAR = (0, 1, 2, 6, 7, 8)  # X Y Z U V W of the offset (A B C are angles)
_NOT_FOUND = "Requested tool {} not found in the tool table"


class ToolMixin:
    """See the module docstring."""

    tools: ToolTable
    has_table: bool  # False: no table configured; T/M6/M61 take any number, G43 H needs one

    def _tool(self, number: float, letter: str, need_entry: bool = True) -> Tool:
        """The table entry of a programmed tool number (LinuxCNC's errors)."""
        if number != round(number):
            raise BlockError("Non integer value for integer", letter)
        if not need_entry and not self.has_table and number >= 0:
            return self.tools.get(int(number)) or Tool(int(number))
        tool = self.tools.get(int(number)) if number >= 0 else None
        if tool is None:
            raise BlockError(_NOT_FOUND.format(int(number)), letter)
        return tool

    def select_tool(self, t: float, line: int) -> None:
        """T: prepare a tool (it must be in the table)."""
        if t < 0:
            raise BlockError("Negative tool id (tool not found)", "T")
        if t != round(t):
            raise BlockError("Tool number must be an integer", "T")
        self._tool(t, "T", need_entry=False)
        self.selected_tool = int(t)
        self._event(line, EventKind.TOOL, {"select": self.selected_tool})

    def change_tool(self, code: int, w: dict[str, float], line: int) -> None:
        """M6 (change to the selected tool) or M61 Q (declare the loaded tool)."""
        if code == 6:
            self.tool = self.selected_tool
            self._event(line, EventKind.TOOL, {"change": self.tool})
        else:
            q = w.get("Q")
            if q is None or q < 0:
                raise BlockError(
                    "Need non-negative Q-word to specify tool number with M61", "M", 61.0
                )
            self._tool(q, "Q", need_entry=False)
            self.tool = int(q)
            self._event(line, EventKind.TOOL, {"set": self.tool})
        self.update_tool_params()

    def update_tool_params(self) -> None:
        """#5400 (loaded tool), #5401..#5409 (its offsets), #5410 (diameter), #5411..#5413.

        Lengths are in the tool table's units (LinuxCNC's machine units).
        """
        tool = self.tools.get(self.tool) or Tool(self.tool)
        num = self.params.num
        s = self.tools.scale
        num[5400] = float(tool.number)
        for k, v in enumerate(tool.offset):
            num[5401 + k] = v / s if k in _LINEAR else v
        num[5410] = tool.diameter / s
        num[5411] = tool.front_angle
        num[5412] = tool.back_angle
        num[5413] = float(tool.orientation)

    def tool_length(self, code: int, w: dict[str, float]) -> None:
        """G43 [H], G43.1 axes, G43.2 H, G49: set the tool offset (mm)."""
        if code == 490:
            self.tlo = [0.0, 0.0, 0.0]
            return
        if code == 431:
            tlo = list(self.tlo)
            for i, a in enumerate(AXES):
                if a in w:
                    tlo[i] = w[a] * self.unit
            self.tlo = tlo
            return
        h = w.get("H", float(self.tool) if code == 430 else -1.0)
        if h == 0.0:  # LinuxCNC: H0 is the loaded tool
            h = float(self.tool)
        tool = self._tool(h, "H")
        if code == 430:
            self.tlo = list(tool.xyz)
        else:
            self.tlo = [self.tlo[i] + tool.xyz[i] for i in range(3)]

    def g10_tool(self, lv: int, w: dict[str, float]) -> None:
        """G10 L1 (set entry), L10 (so that the current point reads the given value), L11."""
        p = w.get("P")
        if p is None or p < 0:
            raise BlockError(f"P value out of range with G10 L{lv}", "P")
        tool = self._tool(p, "P")
        offset = list(tool.offset)
        u = self.unit
        if lv == 11:
            base = [self.params.num.get(5381 + i, 0.0) for i in range(3)]
        else:
            base = [self.g5x[i] + self.g92[i] for i in range(3)]
        for i, a in enumerate(AXES):
            if a in w:
                offset[i] = w[a] * u if lv == 1 else self.pos[i] - base[i] - w[a] * u
        changes: dict[str, object] = {"offset": tuple(offset)}
        if "R" in w:
            changes["diameter"] = 2.0 * w["R"] * u
        if "I" in w:
            changes["front_angle"] = w["I"]
        if "J" in w:
            changes["back_angle"] = w["J"]
        if "Q" in w:
            changes["orientation"] = int(w["Q"])
        self.tools.set(with_values(tool, **changes))
        if tool.number == self.tool:
            self.update_tool_params()
