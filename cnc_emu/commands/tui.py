"""`cnc-emu tui [PROGRAM]`: the interactive terminal UI."""

from __future__ import annotations

import argparse
from pathlib import Path

from cnc_emu.commands.common import add_machine_arg, add_tool_table_args


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `tui` subcommand."""
    p = subparsers.add_parser(
        "tui",
        help="interactive terminal UI: load, plan, run and watch a program",
        description="Load a G-code program, pick a planner and mapper, run it on the emulated "
        "machine and watch feed, chord error and following error live.",
    )
    p.add_argument("program", nargs="?", type=Path, help="G-code file to load at start")
    add_machine_arg(p)
    add_tool_table_args(p)
    p.add_argument("--planner", default="tfss", help="planner plugin (default: tfss)")
    p.add_argument("--mapper", default="exact", help="parameter mapper plugin (default: exact)")
    p.add_argument(
        "--link",
        default="virtual",
        help="link to the drives: virtual (default), socketcan:IFACE, slcan:PORT, serial-pty, none",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="simulated time, as fast as possible (default: paced by the wall clock)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Start the app; returns its exit code."""
    from cnc_emu.registry import MAPPER_GROUP, PLANNER_GROUP, resolve
    from cnc_emu.tui.app import CncEmuApp
    from cnc_emu.tui.session import Session

    resolve(PLANNER_GROUP, args.planner)  # an unknown name fails here, before the screen opens
    resolve(MAPPER_GROUP, args.mapper)
    session = Session(
        machine=args.machine,
        planner=args.planner,
        mapper=args.mapper,
        link=args.link,
        lockstep=args.lockstep,
        tool_table=args.tool_table,
        tool_table_units=args.tool_table_units,
    )
    app = CncEmuApp(session, args.program)
    return int(app.run() or 0)
