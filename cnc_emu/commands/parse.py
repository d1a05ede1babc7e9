"""`cnc-emu parse FILE [--machine M]`: print the canonical program as JSON lines."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from cnc_emu.commands.common import add_machine_arg, add_tool_table_args


def item_to_dict(item: Any) -> dict[str, Any]:
    """One canonical item as the JSON object of the `parse` output (contract in issue 2)."""
    from cnc_emu.gcode.program import ArcMove, Dwell, Event, LineMove, NurbsMove, RapidMove

    out: dict[str, Any] = {"line": item.line, "kind": item.kind}
    if isinstance(item, RapidMove | LineMove | ArcMove | NurbsMove):
        out["start"] = list(item.start)
        out["end"] = list(item.end)
        out["feed"] = None if isinstance(item, RapidMove) else item.feed
        if not isinstance(item, RapidMove):
            out["path_mode"] = item.path_mode.value
            out["blend_tolerance"] = item.blend_tolerance
        if isinstance(item, ArcMove):
            out["center"] = list(item.center)
            out["normal"] = list(item.normal)
            out["turns"] = item.turns
        elif isinstance(item, NurbsMove):
            out["degree"] = item.degree
            out["knots"] = list(item.knots)
            out["points"] = [list(p) for p in item.points]
            out["weights"] = list(item.weights)
    elif isinstance(item, Dwell):
        out["seconds"] = item.seconds
    elif isinstance(item, Event):
        out.update(item.data)
    return out


def run(args: argparse.Namespace) -> int:
    from cnc_emu.commands.common import machine_from_args
    from cnc_emu.gcode import parse_file

    machine = machine_from_args(args)
    program = parse_file(args.file, machine, require_end=args.strict)
    write = sys.stdout.write
    try:
        for item in program.items:
            write(json.dumps(item_to_dict(item)) + "\n")
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. `cnc-emu parse big.ngc | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 0


def register(subparsers: Any) -> None:
    """Add the `parse` subcommand."""
    p = subparsers.add_parser(
        "parse",
        help="interpret a G-code file and print its canonical moves as JSON lines",
        description=(
            "Interpret FILE (RS274/NGC with Fanuc G6.2 and LinuxCNC G5.2 NURBS) and print one "
            "JSON object per canonical segment or event, in mm, mm/s and machine coordinates. "
            "Errors go to stderr as FILE:LINE:COL: message with exit code 2."
        ),
    )
    p.add_argument("file", metavar="FILE", help="G-code program (.ngc)")
    add_machine_arg(p)
    add_tool_table_args(p)
    p.add_argument(
        "--strict",
        action="store_true",
        help="require M2/M30 or a closing %% at the end, as LinuxCNC does",
    )
    p.set_defaults(func=run)
