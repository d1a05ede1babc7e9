"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from typing import Any


def add_machine_arg(p: argparse.ArgumentParser) -> None:
    from cnc_emu.config import preset_names

    p.add_argument(
        "--machine",
        default="default",
        metavar="NAME|PATH",
        help=f"machine preset name ({', '.join(preset_names())}) or path to a TOML file",
    )


def add_tool_table_args(p: argparse.ArgumentParser) -> None:
    """``--tool-table FILE`` and ``--tool-table-units mm|inch`` (override the machine TOML)."""
    p.add_argument(
        "--tool-table",
        default=None,
        metavar="FILE",
        help="LinuxCNC tool table (tool.tbl format); overrides the machine's tool_table",
    )
    p.add_argument(
        "--tool-table-units",
        default=None,
        choices=("mm", "inch"),
        help="length units of the tool table (default: the machine's, else mm)",
    )


def add_smoothing_arg(p: argparse.ArgumentParser) -> None:
    """``--smoothing compress|blend|off`` (overrides the machine's ``[planning] smoothing``)."""
    p.add_argument(
        "--smoothing",
        default=None,
        choices=("compress", "blend", "off"),
        help="G64 corner smoothing: compress (fit runs of short G1 moves by splines, blend the "
        "rest), blend (corner blends and LinuxCNC's collinear merge), off (stop-free corners "
        "capped, no geometry added); default: the machine's [planning] smoothing",
    )


def machine_from_args(args: argparse.Namespace) -> Any:
    """``load_machine(args.machine)`` with the tool table and smoothing options applied."""
    import dataclasses

    from cnc_emu.config import load_machine, with_tool_table

    machine = load_machine(args.machine)
    smoothing = getattr(args, "smoothing", None)
    if smoothing:
        machine = machine.replace(
            planning=dataclasses.replace(machine.planning, smoothing=smoothing)
        )
    return with_tool_table(
        machine, getattr(args, "tool_table", None), getattr(args, "tool_table_units", None)
    )
