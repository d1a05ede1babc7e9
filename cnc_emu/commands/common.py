"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse


def add_machine_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--machine",
        default="default",
        metavar="NAME|PATH",
        help="machine preset name (default, paper-star, paper-fan) or path to a TOML file",
    )
