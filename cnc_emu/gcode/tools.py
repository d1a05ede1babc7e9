"""Tool table in LinuxCNC's ``tool.tbl`` format, kept in mm.

One tool a line: ``T<number> P<pocket> [X.. Y.. Z.. A.. B.. C.. U.. V.. W..] [D<diameter>]
[I<front angle>] [J<back angle>] [Q<orientation>] [;comment]``; blank lines and lines holding
only a comment are skipped. Lengths are read in the table's units (``"mm"`` or ``"inch"``; rs274
on its own reads inches) and stored in mm. Only the X, Y and Z offsets move this machine; the
others are kept for the #5404..#5409 parameters. A malformed table is a
:class:`~cnc_emu.errors.GcodeError` at the table's FILE:LINE:COL.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path

from cnc_emu.errors import GcodeError

UNITS = {"mm": 1.0, "inch": 25.4}
OFFSET_LETTERS = "XYZABCUVW"
_LINEAR = frozenset("XYZUVW")  # A, B, C are angles (degrees): not scaled
_WORD = re.compile(r"\S+")


@dataclass(frozen=True, slots=True)
class Tool:
    """One tool table entry; lengths in mm (angles of A, B, C, I, J in degrees)."""

    number: int
    pocket: int = 0
    offset: tuple[float, ...] = (0.0,) * 9  # X Y Z A B C U V W
    diameter: float = 0.0
    front_angle: float = 0.0
    back_angle: float = 0.0
    orientation: int = 0
    comment: str = ""

    @property
    def xyz(self) -> tuple[float, float, float]:
        """The tool's X, Y, Z offset [mm]."""
        return (self.offset[0], self.offset[1], self.offset[2])


class ToolTable:
    """Tools by number; tool 0 ("no tool") always exists with zero offsets."""

    def __init__(
        self, tools: dict[int, Tool] | None = None, source: str = "<none>", units: str = "mm"
    ) -> None:
        self.tools: dict[int, Tool] = dict(tools or {})
        self.tools.setdefault(0, Tool(0))
        self.source = source
        self.units = units  # the table's length units; #5401.. #5410 are reported in them
        self.scale = UNITS[units]  # [mm per table unit]

    def get(self, number: int) -> Tool | None:
        """The entry of tool ``number``, or None when the table has no such tool."""
        return self.tools.get(number)

    def set(self, tool: Tool) -> None:
        """Write an entry (G10 L1/L10/L11 change the in-memory table only)."""
        self.tools[tool.number] = tool

    def copy(self) -> ToolTable:
        return ToolTable(self.tools, self.source, self.units)

    @classmethod
    def parse(cls, text: str, file: str = "<tool table>", units: str = "mm") -> ToolTable:
        """Read a table in ``tool.tbl`` format; ``units`` is ``"mm"`` or ``"inch"``."""
        if units not in UNITS:
            raise GcodeError(
                f"tool table units must be 'mm' or 'inch', not {units!r}", file=file, line=1, col=1
            )
        scale = UNITS[units]
        tools: dict[int, Tool] = {}
        for n, raw in enumerate(text.splitlines(), start=1):
            body, _, comment = raw.partition(";")
            if not body.strip():
                continue
            vals: dict[str, float] = {}
            for m in _WORD.finditer(body):
                word, col = m.group(), m.start() + 1
                letter = word[0].upper()
                if letter not in "TPDIJQ" + OFFSET_LETTERS:
                    raise GcodeError(
                        f"Unknown tool table word '{word}'", file=file, line=n, col=col
                    )
                if letter in vals:
                    raise GcodeError(
                        f"Two {letter} words in one tool table entry", file=file, line=n, col=col
                    )
                try:
                    v = float(word[1:])
                except ValueError:
                    raise GcodeError(
                        f"Bad number in tool table word '{word}'", file=file, line=n, col=col
                    ) from None
                if v != v or v in (float("inf"), float("-inf")):
                    raise GcodeError(
                        f"Bad number in tool table word '{word}'", file=file, line=n, col=col
                    )
                if letter in "TPQ" and v != int(v):
                    raise GcodeError(
                        f"{letter} must be an integer in tool table word '{word}'",
                        file=file,
                        line=n,
                        col=col,
                    )
                vals[letter] = v
            if "T" not in vals:
                raise GcodeError(
                    "Tool table entry without a T word",
                    file=file,
                    line=n,
                    col=1 + raw.find(body.strip()),
                )
            t = int(vals["T"])
            if t < 0:
                raise GcodeError("Negative tool number in tool table", file=file, line=n, col=1)
            if t in tools:
                raise GcodeError(
                    f"Tool {t} appears twice in the tool table", file=file, line=n, col=1
                )
            offset = tuple(
                vals.get(a, 0.0) * (scale if a in _LINEAR else 1.0) for a in OFFSET_LETTERS
            )
            tools[t] = Tool(
                number=t,
                pocket=int(vals.get("P", t)),
                offset=offset,
                diameter=vals.get("D", 0.0) * scale,
                front_angle=vals.get("I", 0.0),
                back_angle=vals.get("J", 0.0),
                orientation=int(vals.get("Q", 0)),
                comment=comment.strip(),
            )
        return cls(tools, file, units)

    @classmethod
    def load(cls, path: str | Path, units: str = "mm") -> ToolTable:
        """Read a tool table file (a missing or unreadable file is a GcodeError)."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else "not UTF-8"
            raise GcodeError(
                f"cannot read tool table: {why}", file=str(path), line=1, col=1
            ) from None
        return cls.parse(text, str(path), units)


def with_values(tool: Tool, **changes: object) -> Tool:
    """A copy of ``tool`` with fields changed."""
    return replace(tool, **changes)  # type: ignore[arg-type]
