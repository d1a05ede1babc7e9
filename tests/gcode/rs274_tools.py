"""Run LinuxCNC's rs274 and turn its canonical output into comparable moves (test helper).

Not a test module: ``record()`` writes the fixtures (``python tests/gcode/rs274_tools.py``), and
the agreement tests import ``canon_moves``/``compare`` from here. rs274 prints positions in
program coordinates and program units; offsets come as SET_G5X_OFFSET / SET_G92_OFFSET /
USE_TOOL_LENGTH_OFFSET lines, so machine mm = (position + g5x + g92 + tool offset) x units.
rs274 reads the tool table (``TOOL_TABLE``) in inches, so cnc-emu reads it with units "inch".
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
PROGRAMS = HERE / "rs274"
TOOL_TABLE = HERE.parent / "fixtures" / "rs274_tools.tbl"
SUB_PATH = PROGRAMS / "lib"  # subroutine files found through the path (SUBROUTINE_PATH)
SUB_PREFIX = "sub_"  # rs274/sub_*.ngc are subroutine files next to the programs, not programs
_CALL = re.compile(r"^\s*\d+\s+N\S*\s+([A-Z_0-9]+)\((.*)\)\s*$")


@dataclass(frozen=True, slots=True)
class CanonMove:
    kind: str  # rapid | line | arc | nurbs
    end: tuple[float, float, float] | None  # machine mm (None for nurbs)
    feed: float | None  # mm/s
    center: tuple[float, float, float] | None = None
    normal: tuple[float, float, float] | None = None
    turns: int | None = None
    n_points: int | None = None
    scale: float = 1.0  # mm per printed unit (rs274 prints 4 decimals in program units)


def run_rs274(program: Path, tool_table: Path = TOOL_TABLE) -> dict:
    """Run rs274 on ``program``; return {"rc", "canon", "error", "error_text"}."""
    exe = shutil.which("rs274")
    if exe is None:
        raise RuntimeError("rs274 not installed")
    for _attempt in range(4):  # rs274 occasionally dies from a signal on a loaded machine
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out.txt"
            ini = Path(tmp) / "rs274.ini"
            ini.write_text(f"[RS274NGC]\nSUBROUTINE_PATH = {SUB_PATH}\n")
            cmd = [exe, "-g", "-n", "2", "-t", str(tool_table), "-i", str(ini)]
            # rs274 finds subroutine files in its working directory, and keeps the tool table
            # in $HOME/.tool.mmap: a private HOME keeps concurrent runs from sharing it
            proc = subprocess.run(
                [*cmd, str(program.resolve()), str(out)],
                capture_output=True,
                text=True,
                timeout=60,
                cwd=program.resolve().parent,
                env={**os.environ, "HOME": tmp},
            )
            canon = out.read_text().splitlines() if out.exists() else []
        if proc.returncode >= 0:
            break
    else:
        raise RuntimeError(f"rs274 killed by signal {-proc.returncode} on {program}")
    err = [ln for ln in proc.stderr.splitlines() if ln.strip() and ln.strip() != "executing"]
    err += [ln for ln in proc.stdout.splitlines() if ln.strip() and ln.strip() != "executing"]
    return {
        "rc": proc.returncode,
        "canon": canon,
        "error": err[0].replace("executing", "").strip() if err and proc.returncode else "",
        "error_text": err[1].strip() if len(err) > 1 and proc.returncode else "",
    }


def _floats(args: str) -> list[float]:
    return [float(a) for a in args.split(",") if a.strip() and _isnum(a)]


def _isnum(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def canon_moves(
    canon: list[str], nurbs_ends: list[tuple[float, float, float]] | None = None
) -> list[CanonMove]:
    """Moves of an rs274 canonical listing in machine mm and mm/s (zero-length lines dropped).

    rs274 prints NURBS_FEED without its end point; ``nurbs_ends`` (the last control point of
    each NURBS, in order) lets the zero-length test of the following moves work.
    """
    ends = list(nurbs_ends or [])
    scale = 1.0
    g5x = [0.0, 0.0, 0.0]
    g92 = [0.0, 0.0, 0.0]
    tlo = [0.0, 0.0, 0.0]
    feed = 0.0  # program units per minute
    plane = "XY"
    pos = [0.0, 0.0, 0.0]
    moves: list[CanonMove] = []
    for raw in canon:
        m = _CALL.match(raw)
        if not m:
            continue
        name, args = m.group(1), m.group(2)
        if name == "USE_LENGTH_UNITS":
            scale = 25.4 if "INCHES" in args else 1.0
        elif name == "SET_G5X_OFFSET":
            v = _floats(args)
            g5x = [v[1] * scale, v[2] * scale, v[3] * scale]
        elif name == "SET_G92_OFFSET":
            v = _floats(args)
            g92 = [v[0] * scale, v[1] * scale, v[2] * scale]
        elif name == "USE_TOOL_LENGTH_OFFSET":
            v = [float(a) for a in args.replace(",", " ").split()]
            tlo = [v[0] * scale, v[1] * scale, v[2] * scale]
        elif name == "SET_FEED_RATE":
            feed = _floats(args)[0]
        elif name == "SELECT_PLANE":
            plane = args.replace("CANON_PLANE_", "").strip()
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            v = _floats(args)
            end = [v[k] * scale + g5x[k] + g92[k] + tlo[k] for k in range(3)]
            if max(abs(end[k] - pos[k]) for k in range(3)) <= 0.5e-4 * scale + 1e-9:
                continue  # zero-length within rs274's print resolution
            kind = "rapid" if name == "STRAIGHT_TRAVERSE" else "line"
            f = None if kind == "rapid" else feed * scale / 60.0
            moves.append(CanonMove(kind, tuple(end), f, scale=scale))  # type: ignore[arg-type]
            pos = end
        elif name == "ARC_FEED":
            v = _floats(args)
            e1, e2, c1, c2, rot, e3 = v[:6]
            idx = {"XY": (0, 1, 2), "XZ": (2, 0, 1), "YZ": (1, 2, 0)}[plane]
            normal = [0.0, 0.0, 0.0]
            normal[idx[2]] = 1.0
            end = [0.0, 0.0, 0.0]
            center = [0.0, 0.0, 0.0]
            end[idx[0]], end[idx[1]], end[idx[2]] = e1, e2, e3
            center[idx[0]], center[idx[1]] = c1, c2
            end = [end[k] * scale + g5x[k] + g92[k] + tlo[k] for k in range(3)]
            center = [center[k] * scale + g5x[k] + g92[k] + tlo[k] for k in range(3)]
            center[idx[2]] = pos[idx[2]]
            moves.append(
                CanonMove(
                    "arc",
                    tuple(end),  # type: ignore[arg-type]
                    feed * scale / 60.0,
                    tuple(center),  # type: ignore[arg-type]
                    tuple(normal),  # type: ignore[arg-type]
                    int(rot),
                    scale=scale,
                )
            )
            pos = end
        elif name == "NURBS_FEED":
            n = int(args.split(",")[0])
            moves.append(CanonMove("nurbs", None, feed * scale / 60.0, n_points=n))
            pos = list(ends.pop(0)) if ends else [math.nan, math.nan, pos[2]]
    return moves


def record(patterns: list[str] | None = None) -> None:
    """Re-record the fixtures ``rs274/NAME.rs274.json`` from the installed rs274.

    ``patterns`` (glob patterns of NAME, e.g. ``tool_*``) limit it; by default every fixture.
    """
    progs = [p for p in sorted(PROGRAMS.glob("*.ngc")) if not p.stem.startswith(SUB_PREFIX)]
    if patterns:
        progs = [p for p in progs if any(p.match(f"{pat}.ngc") for pat in patterns)]
    for prog in progs:
        data = run_rs274(prog)
        (PROGRAMS / f"{prog.stem}.rs274.json").write_text(json.dumps(data, indent=1) + "\n")
        print(prog.name, "rc", data["rc"], data["error"])


if __name__ == "__main__":
    record(sys.argv[1:])
    sys.exit(0)
