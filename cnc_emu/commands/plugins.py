"""`cnc-emu plugins`: every registered planner and mapper with its origin and description."""

from __future__ import annotations

import argparse
import json

from rich.console import Console
from rich.table import Table

from cnc_emu.registry import MAPPER_GROUP, PLANNER_GROUP, describe


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plugins",
        help="list planner and mapper plugins",
        description="List every planner (cnc_emu.planners) and parameter mapper (cnc_emu.mappers) "
        "registered through entry points or at run time, with origin and description.",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object per plugin")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    infos = describe(PLANNER_GROUP) + describe(MAPPER_GROUP)
    if args.json:
        for info in infos:
            print(
                json.dumps(
                    {
                        "group": info.group,
                        "name": info.name,
                        "origin": info.origin,
                        "target": info.target,
                        "description": info.description,
                    }
                )
            )
        return 0
    table = Table(title="cnc-emu plugins")
    for col in ("kind", "name", "origin", "target", "description"):
        table.add_column(col)
    for info in infos:
        kind = "planner" if info.group == PLANNER_GROUP else "mapper"
        table.add_row(kind, info.name, info.origin, info.target, info.description)
    Console().print(table)
    return 0
