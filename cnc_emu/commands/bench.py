"""`cnc-emu bench [--json] [--quick]`: one table of performance figures, each beside its peer.

Every figure that has a peer (toppra, ruckig, LinuxCNC rs274) is measured in the same run as the
peer, on the same input. Pieces whose module or peer is missing report "n/a" with the reason
instead of failing the benchmark. ``--quick`` shortens the timed durations and sizes (for
tests and CI); the README table comes from a full run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

from rich.console import Console
from rich.table import Table

from cnc_emu.commands import bench_pieces
from cnc_emu.commands.bench_pieces import Figure


@dataclass(frozen=True, slots=True)
class Piece:
    """A benchmark piece: a title and a function ``(quick) -> list[Figure]``."""

    group: str
    run: Callable[[bool], list[Figure]]


def machine_info() -> dict[str, Any]:
    """The machine the benchmark ran on."""
    import numpy

    info = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
    }
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def run_pieces(pieces: list[Piece], quick: bool, on_piece: Callable[[str], None] | None = None):
    """Run every piece; a piece that raises yields one "n/a" figure naming the reason."""
    figures: list[Figure] = []
    for piece in pieces:
        if on_piece:
            on_piece(piece.group)
        try:
            figures.extend(piece.run(quick))
        except Exception as exc:  # noqa: BLE001 - a missing piece must not stop the benchmark
            figures.append(Figure(piece.group, "n/a", None, note=_reason(exc)))
    return figures


def _reason(exc: BaseException) -> str:
    if isinstance(exc, ModuleNotFoundError):
        return f"not available: module {exc.name} missing"
    if isinstance(exc, ImportError | AttributeError):
        return f"not available: {exc}"
    return f"failed: {type(exc).__name__}: {exc}"


def default_pieces() -> list[Piece]:
    """The benchmark pieces in table order."""
    return [Piece(g, f) for g, f in bench_pieces.PIECES]


def figures_table(figures: list[Figure], info: dict[str, Any]) -> Table:
    """The rich table of `figures`, with the machine in the caption."""
    caption = (
        f"{info.get('cpu', info.get('processor'))}, {info['cpu_count']} CPUs, "
        f"{info['platform']}, Python {info['python']}, numpy {info['numpy']}"
    )
    table = Table(title="cnc-emu bench", caption=caption, title_justify="left")
    table.add_column("benchmark")
    table.add_column("figure")
    table.add_column("cnc-emu", justify="right")
    table.add_column("peer", justify="right")
    table.add_column("ratio", justify="right")
    table.add_column("note")
    for cells in _cells(figures):
        table.add_row(*cells)
    return table


def _cells(figures: list[Figure]) -> list[tuple[str, ...]]:
    """Table cells per figure: the group name only on its first row."""
    out = []
    last = None
    for f in figures:
        group = f.group if f.group != last else ""
        last = f.group
        peer = f"{format_value(f.peer, f.unit)} ({f.peer_name})" if f.peer is not None else ""
        ratio = f"{f.ratio:.3g}" if f.ratio is not None else ""
        out.append((group, f.name, format_value(f.ours, f.unit), peer, ratio, f.note))
    return out


def figures_markdown(figures: list[Figure], info: dict[str, Any]) -> str:
    """The figures as a GitHub markdown table, with the machine line under it (for the README)."""
    rows = [
        "| benchmark | figure | cnc-emu | peer | ratio | note |",
        "|---|---|---:|---:|---:|---|",
    ]
    for cells in _cells(figures):
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    machine = (
        f"Measured on {info.get('cpu', info.get('processor'))}, {info['cpu_count']} CPUs, "
        f"{info['platform']}, Python {info['python']}, numpy {info['numpy']}."
    )
    return "\n".join(rows) + "\n\n" + machine + "\n"


def format_value(v: float | None, unit: str) -> str:
    """A value with its unit, 4 significant digits."""
    if v is None:
        return "n/a"
    if unit in ("count", ""):
        return f"{v:.4g}" if not float(v).is_integer() else f"{int(v)}"
    return f"{v:.4g} {unit}"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand."""
    p = subparsers.add_parser(
        "bench",
        help="performance figures against toppra, ruckig and rs274",
        description=__doc__.split("\n\n", 1)[1],
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--quick", action="store_true", help="short durations and sizes")
    p.add_argument("--markdown", action="store_true", help="print a markdown table (README)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run the benchmark and print the table (or JSON)."""
    err = Console(stderr=True)
    info = machine_info()
    interactive = not args.json and not getattr(args, "markdown", False)
    status = err.status("bench") if interactive else None

    def on_piece(group: str) -> None:
        if status is not None:
            status.update(f"bench: {group}")

    if status is not None:
        with status:
            figures = run_pieces(default_pieces(), args.quick, on_piece)
    else:
        figures = run_pieces(default_pieces(), args.quick, on_piece)
    if getattr(args, "markdown", False):
        print(figures_markdown(figures, info), end="")
    elif args.json:
        out = {
            "machine": info,
            "quick": args.quick,
            "figures": [{**asdict(f), "ratio": f.ratio} for f in figures],
        }
        print(json.dumps(out, indent=2))
    else:
        console = Console()
        if not console.is_terminal:
            console.width = 160  # files and pipes get the whole table, not 80 columns
        console.print(figures_table(figures, info))
    return 0
