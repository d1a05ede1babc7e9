"""`cnc-emu` console script: one subcommand per module in cnc_emu.commands.

Each command module defines ``register(subparsers) -> None`` that adds its parser and sets
``func`` (``func(args) -> int``). Errors derived from CncEmuError are printed as one line on
stderr (G-code errors as ``FILE:LINE:COL: message``) with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from cnc_emu import __version__
from cnc_emu.errors import CncEmuError

COMMANDS = (
    "parse",
    "plugins",
    "plan",
    "run",
    "compare",
    "drives",
    "tui",
    "check",
    "bench",
    "sweep",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cnc-emu",
        description="CNC controller emulator: G-code -> feed planning -> interpolation -> drives",
    )
    parser.add_argument("--version", action="version", version=f"cnc-emu {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"cnc_emu.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except CncEmuError as exc:
        print(
            f"cnc-emu {args.command}: {exc}" if not _is_located(exc) else str(exc), file=sys.stderr
        )
        return 2
    except KeyboardInterrupt:
        print("cnc-emu: interrupted", file=sys.stderr)
        return 130


def _is_located(exc: Exception) -> bool:
    from cnc_emu.errors import GcodeError

    return isinstance(exc, GcodeError)


if __name__ == "__main__":
    sys.exit(main())
