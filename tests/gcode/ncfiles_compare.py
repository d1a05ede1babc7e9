"""Compare cnc-emu with rs274 on LinuxCNC's sample programs (a local tool, not a test module).

``python tests/gcode/ncfiles_compare.py [NCFILES_DIR] [--tool-table FILE]`` runs every top-level
``*.ngc`` of the ``linuxcnc-uspace`` package's ``ncfiles`` directory through both interpreters,
with the tool table in inches for both, ``--strict`` (M2/M30 or ``%`` required) and a machine of
±10 m travel, and prints one row a program: agree, both-reject, differ, only-cnc-emu-rejects or
only-rs274-rejects. The reference moves are rs274's canonical moves made absolute (G5x, G92 and
tool length offsets added, as LinuxCNC's canon layer does; see ``rs274_tools.canon_moves``).
Nothing of LinuxCNC is copied into the repository: the programs are read where they are installed.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

from rs274_tools import canon_moves, run_rs274

from cnc_emu.config import load_machine, with_overrides
from cnc_emu.errors import CncEmuError
from cnc_emu.gcode import parse_file
from cnc_emu.gcode.program import ArcMove, LineMove, NurbsMove, RapidMove

DEFAULT_TABLE = Path("/usr/share/doc/linuxcnc/examples/sample-configs/common/tool.tbl")
TOL = 1e-3  # [mm] rs274 prints 4 decimals in program units (inch programs: 2.5e-3 mm)


def ncfiles_dir() -> Path | None:
    """The installed ncfiles directory, or None."""
    try:
        out = subprocess.run(["dpkg", "-L", "linuxcnc-uspace"], capture_output=True, text=True)
    except OSError:
        return None
    for line in out.stdout.splitlines():
        if line.endswith("/ncfiles"):
            return Path(line)
    return None


def _ours(items: tuple) -> list[tuple]:
    out = []
    for it in items:
        if isinstance(it, RapidMove):
            out.append(("rapid", it.end, None))
        elif isinstance(it, LineMove):
            out.append(("line", it.end, None))
        elif isinstance(it, ArcMove):
            out.append(("arc", it.end, it.center))
        elif isinstance(it, NurbsMove):
            out.append(("nurbs", None, None))
    return out


def _close(a, b, tol: float) -> bool:
    if a is None or b is None:
        return a is b
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def compare(program: Path, table: Path, machine) -> tuple[str, str]:
    """(verdict, detail) for one program."""
    ref = run_rs274(program, table)
    try:
        prog = parse_file(
            program, machine, require_end=True, tool_table=table, tool_table_units="inch"
        )
    except CncEmuError as exc:
        if ref["rc"] != 0:
            return "both-reject", f"rs274: {ref['error']} | cnc-emu: {exc}"
        return "only-cnc-emu-rejects", str(exc)
    if ref["rc"] != 0:
        return "only-rs274-rejects", ref["error"]
    ends = [it.end for it in prog.motions if isinstance(it, NurbsMove)]
    theirs = canon_moves(ref["canon"], ends)
    ours = _ours(prog.items)
    if len(ours) != len(theirs):
        return "differ", f"{len(ours)} moves vs rs274's {len(theirs)}"
    for k, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        tol = max(TOL, 0.5e-4 * b.scale * 2)
        if a[0] != b.kind or not _close(a[1], b.end, tol):
            return "differ", f"move {k}: {a[0]} {a[1]} vs rs274 {b.kind} {b.end}"
        if a[0] == "arc" and not _close(a[2], b.center, tol):
            return "differ", f"move {k}: arc center {a[2]} vs rs274 {b.center}"
    return "agree", f"{len(ours)} moves"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", nargs="?", type=Path, default=None)
    ap.add_argument("--tool-table", type=Path, default=DEFAULT_TABLE)
    args = ap.parse_args(argv)
    d = args.dir or ncfiles_dir()
    if d is None or not d.is_dir():
        print("no ncfiles directory (is linuxcnc-uspace installed?)", file=sys.stderr)
        return 2
    big = {f"axes.*.{k}": v for k, v in (("min", -10000.0), ("max", 10000.0))}
    machine = with_overrides(load_machine("default"), big)
    counts: Counter[str] = Counter()
    for program in sorted(d.glob("*.ngc")):
        verdict, detail = compare(program, args.tool_table, machine)
        counts[verdict] += 1
        print(f"{verdict:22s} {program.name:55s} {detail[:160]}")
    total = sum(counts.values())
    print(f"\n{total} programs: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return 0 if math.isfinite(total) else 1


if __name__ == "__main__":
    sys.exit(main())
