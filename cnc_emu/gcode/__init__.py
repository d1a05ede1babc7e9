"""G-code interpreter: RS274/NGC as LinuxCNC defines it, plus Fanuc G6.2 and LinuxCNC G5.2 NURBS.

``parse_file`` / ``parse_string`` return a validated :class:`Program` of canonical items in mm,
mm/s and machine coordinates, or raise :class:`cnc_emu.errors.GcodeError` (FILE:LINE:COL).

Pipeline: :mod:`lexer` (comments, words, ``[ ]`` expressions, parameters, O-words; a one-regex
path for plain ``[G1] X Y Z F`` lines) -> :mod:`interpreter` (program counter, O-word control
flow via :mod:`control`) -> :mod:`block` / :mod:`moves` (modal state, offsets, motion in
LinuxCNC's order of execution) -> :mod:`nurbs_modes` (G6.2, G5.2/G5.3, G5, G5.1) and
:mod:`limits` (soft limits: lines by end point, arcs by extent, NURBS by the curve).

:mod:`tooling` (tool table of :mod:`tools`: T, M6, M61, G43.., G10 L1/L10/L11, #5400..),
:mod:`cycles` (canned cycles), :mod:`compensation` (cutter radius compensation), polar words
(@, ^) in :mod:`moves`, and subroutine files loaded by the :mod:`interpreter`.

Deliberate differences from LinuxCNC: zero-length moves are dropped; a program may end at the
end of the text unless ``require_end=True``; a G5.2 definition left open by another motion is an
error (LinuxCNC drops it silently); A/B/C/U/V/W axes, G33/G76, G84/G87 and the lathe cycles are
rejected; without a tool table T/M6/M61 take any number but G43 H and G41 D need the tool; G88
retracts with a rapid after its pause (LinuxCNC leaves that to the operator); offsets and stored
positions (#5161.., #5181.., #5211.., #5221..) are kept in mm. The README lists them all.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cnc_emu.config import MachineConfig
from cnc_emu.errors import GcodeError
from cnc_emu.gcode.program import (
    ArcMove,
    Dwell,
    Event,
    EventKind,
    LineMove,
    NurbsMove,
    PathMode,
    Program,
    RapidMove,
)
from cnc_emu.gcode.tools import Tool, ToolTable

__all__ = [
    "ArcMove",
    "Dwell",
    "Event",
    "EventKind",
    "LineMove",
    "NurbsMove",
    "PathMode",
    "Program",
    "RapidMove",
    "Tool",
    "ToolTable",
    "parse_file",
    "parse_string",
    "tool_table_for",
]


def tool_table_for(
    machine: MachineConfig | None,
    tool_table: ToolTable | str | Path | None = None,
    tool_table_units: str | None = None,
) -> ToolTable | None:
    """The tool table to use: ``tool_table`` if given (a table or a file), else the machine's."""
    if isinstance(tool_table, ToolTable):
        return tool_table
    units = tool_table_units or (machine.tool_table_units if machine is not None else "mm")
    if tool_table is None and machine is not None and machine.tool_table is not None:
        tool_table = machine.tool_table
    if tool_table is None:
        return None
    return ToolTable.load(tool_table, units)


def parse_string(
    text: str,
    file: str = "<string>",
    machine: MachineConfig | None = None,
    *,
    max_loop_iterations: int | None = None,
    block_delete: bool = False,
    require_end: bool = False,
    tool_table: ToolTable | str | Path | None = None,
    tool_table_units: str | None = None,
    subroutine_path: Sequence[str | Path] | None = None,
) -> Program:
    """Interpret G-code text; soft limits are checked when a machine config is given.

    ``block_delete`` is the operator's block-delete switch: when on, lines starting with ``/``
    are skipped (off by default, as in LinuxCNC and rs274). ``require_end`` applies LinuxCNC's
    rule that a program ends with M2/M30 or a closing ``%`` ("File ended with no percent sign
    or program end"); by default the end of the text also ends the program.

    ``tool_table`` (a :class:`ToolTable` or a ``tool.tbl`` file read in ``tool_table_units``)
    overrides the machine's ``tool_table``; with neither, only tool 0 exists. ``o<name> call``
    of a subroutine not defined in the text loads ``name.ngc`` from the program's directory,
    then from ``subroutine_path`` (default: the machine's ``subroutine_path``).
    """
    from cnc_emu.gcode.interpreter import Interpreter

    return Interpreter(
        text,
        file,
        machine,
        max_loop_iterations=max_loop_iterations,
        block_delete=block_delete,
        require_end=require_end,
        tools=tool_table_for(machine, tool_table, tool_table_units),
        subroutine_path=subroutine_path,
    ).run()


def parse_file(path: str | Path, machine: MachineConfig | None = None, **kwargs: Any) -> Program:
    """Read and interpret a G-code file (UTF-8; undecodable bytes are a GcodeError)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise GcodeError(
            f"cannot read file: {exc.strerror}", file=str(path), line=1, col=1
        ) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise GcodeError(
            "Bad character used (not UTF-8)", file=str(path), line=line, col=col
        ) from None
    return parse_string(text, str(path), machine, **kwargs)
